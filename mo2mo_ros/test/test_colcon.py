"""A user's colcon workspace: this repository at src/mo2mo_ros, built with pip colcon over the wheels.

The repository's files (tracked and untracked, not ignored: what a clone holds) are copied to
<tmp>/src/mo2mo_ros and built with the one command docs/colcon.md gives (plain `colcon build`: the
repository holds the packages mo2mo_ros/ and mo2mo_msgs/ side by side), with this interpreter's
environment (the Jazzy wheels) as the underlay, as `source .venv/bin/activate; export
AMENT_PREFIX_PATH=$VIRTUAL_ENV` makes it. Then, with install/setup.bash sourced, both packages
must resolve to install/ and sim_robot started from install/mo2mo_ros/lib/mo2mo_ros/ must publish
its state with the installed config's home position and exit 0 on SIGINT; rosdep's crawler must
see both manifests; `colcon test` must collect the whole suite (the count pytest collects here),
and `colcon test-result` must report a failing test as a failure.
"""
from __future__ import annotations

import importlib.metadata
import json
import os
from pathlib import Path
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from mo2mo_msgs.msg import RobotState
from mo2mo_ros.nodes.common import CONTROL_QOS
from mo2mo_ros.testing import NodeHarness, wait_until

PACKAGE = Path(__file__).resolve().parents[1]   # the mo2mo_ros package folder
ROOT = PACKAGE.parent                           # the repository: mo2mo_ros/ and mo2mo_msgs/
BIN = Path(sys.executable).parent


def documented_command(path: Path) -> list[str]:
    """The `colcon build ...` line of a file's code blocks (every one of them must be the same)."""
    lines = {line.split('#')[0].split('&&')[0].strip() for line in path.read_text().splitlines()
             if line.startswith('colcon build')}
    assert len(lines) <= 1, f'{path.name} gives different colcon commands: {lines}'
    return shlex.split(lines.pop()) if lines else []


def sourced_environment(ws: Path, env: dict) -> dict:
    out = subprocess.run(['bash', '-c', 'source install/setup.bash >/dev/null && env -0'], cwd=ws, env=env,
                         check=True, capture_output=True, timeout=60).stdout
    return dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    command = documented_command(ROOT / 'docs' / 'colcon.md')
    assert command[:2] == ['colcon', 'build'], 'docs/colcon.md gives no `colcon build` command'
    ws = tmp_path_factory.mktemp('colcon_ws')
    files = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard', '-z'], cwd=ROOT, check=True,
                           capture_output=True, timeout=60).stdout.decode().split('\0')
    for name in filter(None, files):
        source, target = ROOT / name, ws / 'src' / 'mo2mo_ros' / name
        if source.is_file():   # a tracked file deleted in the working tree is no file of a clone
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    env = {k: v for k, v in os.environ.items()
           if k not in ('COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'PYTHONPATH', 'MAKEFLAGS')}
    env.update(PATH=f'{BIN}{os.pathsep}{env.get("PATH", "")}', VIRTUAL_ENV=sys.prefix,
               AMENT_PREFIX_PATH=sys.prefix, COLCON_HOME=str(ws / '.colcon'),
               # colcon's own default adds -l<cpus>: one job at a time while other work loads the machine
               MAKEFLAGS=f'-j{os.cpu_count()}')
    colcon = BIN / 'colcon'
    assert colcon.is_file(), f'no colcon in {BIN}: pip install -r requirements.txt'
    t0 = time.monotonic()
    # the limit only catches a hang: at load 13 (a clean-clone suite beside three other test runs)
    # this build of both packages from scratch ran past 900 s
    result = subprocess.run([str(colcon), *command[1:]], cwd=ws, env=env, capture_output=True, text=True,
                            timeout=2400)
    seconds = time.monotonic() - t0
    output = result.stdout + result.stderr
    logs = sorted((ws / 'log').glob('latest_build/*/stderr.log'))
    assert result.returncode == 0, (f'{shlex.join(command)} exited {result.returncode} after {seconds:.0f} s:\n'
                                    f'{output[-4000:]}\n' + ''.join(p.read_text()[-3000:] for p in logs))
    print(f'colcon build: {seconds:.1f} s')
    yield ws, sourced_environment(ws, env), output
    shutil.rmtree(ws, ignore_errors=True)


def test_readme_and_docs_give_the_tested_command():
    docs = documented_command(ROOT / 'docs' / 'colcon.md')
    assert docs == ['colcon', 'build'], f'docs/colcon.md builds with {shlex.join(docs)}: plain colcon build finds both'
    readme = documented_command(ROOT / 'README.md')
    assert readme in ([], docs), f'README.md builds with {shlex.join(readme)}, docs/colcon.md with plain colcon build'


def test_the_documented_build_installs_both_packages(workspace):
    ws, env, output = workspace
    assert 'Finished <<< mo2mo_msgs' in output and 'Finished <<< mo2mo_ros' in output, output[-2000:]
    install = ws / 'install'
    for package in ('mo2mo_ros', 'mo2mo_msgs'):
        assert (install / package / 'share' / package / 'package.xml').is_file()
        assert (install / package / 'share/ament_index/resource_index/packages' / package).is_file()
    assert (install / 'mo2mo_ros/share/mo2mo_ros/config/sim_follower.yaml').is_file()
    declared = {ep.name for ep in importlib.metadata.distribution('mo2mo_ros').entry_points
                .select(group='console_scripts')}
    installed = {p.name for p in (install / 'mo2mo_ros/lib/mo2mo_ros').iterdir() if os.access(p, os.X_OK)}
    assert installed == declared
    # what a process of the sourced workspace resolves: both packages from install/, not the underlay
    probe = ('import json, sys, mo2mo_msgs, mo2mo_ros\n'
             'from ament_index_python.packages import get_package_prefix\n'
             'from rclpy.type_support import check_for_type_support\n'
             'from mo2mo_msgs.msg import RobotState\n'
             'from mo2mo_ros.tools.processes import ros2_run_path\n'
             'check_for_type_support(RobotState)\n'
             'ext = [m.__file__ for n, m in list(sys.modules.items()) if n.startswith("mo2mo_msgs.mo2mo_msgs_s__")]\n'
             'ext += sorted({l.split()[-1] for l in open("/proc/self/maps") if "/libmo2mo_msgs__" in l})\n'
             'print(json.dumps(dict(msgs=mo2mo_msgs.__file__, ros=mo2mo_ros.__file__, ext=ext,\n'
             '    prefixes=[get_package_prefix(p) for p in ("mo2mo_ros", "mo2mo_msgs")],\n'
             '    executable=str(ros2_run_path("mo2mo_ros", "sim_robot")))))\n')
    result = subprocess.run([sys.executable, '-c', probe], cwd=ws, env=env, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout.splitlines()[-1])
    paths = [found['msgs'], found['ros'], *found['ext'], *found['prefixes'], found['executable']]
    assert len(found['ext']) >= 3 and all(Path(p).resolve().is_relative_to(install.resolve()) for p in paths), found


def test_rosdep_sees_both_packages(workspace):
    """`rosdep install --from-paths src` (rosdep2.catkin_packages.find_catkin_packages_in) and bloom
    crawl with catkin_pkg, which stops at the first package.xml: both manifests, side by side."""
    from catkin_pkg.packages import find_packages
    ws, _, _ = workspace
    found = {path: package.name for path, package in find_packages(str(ws / 'src')).items()}
    assert found == {'mo2mo_ros/mo2mo_msgs': 'mo2mo_msgs', 'mo2mo_ros/mo2mo_ros': 'mo2mo_ros'}, found


def colcon_test(ws: Path, env: dict, *args: str) -> tuple[subprocess.CompletedProcess, str]:
    """`colcon test ARGS` in the sourced workspace (both packages); its result and output, pytest's
    included (--event-handlers console_direct+, as ROS users see a test's output: colcon-output
    otherwise keeps a package's stdout in log/latest_test/)."""
    result = subprocess.run([str(BIN / 'colcon'), 'test', '--event-handlers', 'console_direct+', *args],
                            cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    return result, result.stdout + result.stderr


def collected(text: str) -> set[str]:
    return {line.strip() for line in text.splitlines() if '::' in line and not line.startswith(' ')}


def test_colcon_test_collects_the_whole_suite(workspace):
    """Plain `colcon test` runs pytest on test/ (setup.py's 'test' extra names pytest: without it
    colcon ran 0 tests and passed); collected only, the same tests as pytest collects here."""
    ws, env, _ = workspace
    result, text = colcon_test(ws, env, '--pytest-args', ' --collect-only', ' -q')
    assert result.returncode == 0, text[-3000:]
    assert 'Finished <<< mo2mo_ros' in text and 'Finished <<< mo2mo_msgs' in text, text[-3000:]
    here = subprocess.run([sys.executable, '-m', 'pytest', '--collect-only', '-q', '-p', 'no:cacheprovider'],
                          cwd=PACKAGE, capture_output=True, text=True, timeout=600)
    assert here.returncode == 0, here.stdout[-3000:] + here.stderr[-3000:]
    expected = collected(here.stdout)
    functions = sum(len(re.findall(r'^(?:async )?def test_', f.read_text(), re.M))
                    for f in (PACKAGE / 'test').glob('test_*.py'))
    assert len(expected) >= functions > 100, (functions, here.stdout[-2000:])   # the suite, not a handful
    assert collected(text) == expected, (sorted(collected(text) ^ expected)[:20], text[-3000:])


def test_colcon_test_result_reports_a_failure_as_a_failure(workspace):
    """Real tests pass under `colcon test` (mo2mo_ros from src/, mo2mo_msgs from install/); a
    failing one makes `colcon test --return-code-on-test-failure` and `colcon test-result` fail."""
    ws, env, _ = workspace
    real = 'test/test_windowing.py'
    result, text = colcon_test(ws, env, '--return-code-on-test-failure', '--pytest-args', real)
    assert result.returncode == 0, text[-3000:]
    passed = subprocess.run([str(BIN / 'colcon'), 'test-result', '--verbose'], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=120)
    assert passed.returncode == 0, passed.stdout
    count = int(re.search(r'(\d+) tests, 0 errors, 0 failures', passed.stdout).group(1))
    assert count > 0, passed.stdout
    probe = ws / 'src/mo2mo_ros/mo2mo_ros/test/test_colcon_probe.py'
    # its kind marked in the module (test/kinds.py: a module of neither table fails the run)
    probe.write_text('import pytest\n\npytestmark = pytest.mark.unit\n\n\n'
                     'def test_passes():\n    assert 1 + 1 == 2\n\n\n'
                     'def test_fails():\n    assert 1 + 1 == 3\n')
    try:
        result, text = colcon_test(ws, env, '--return-code-on-test-failure', '--pytest-args', real,
                                   probe.relative_to(probe.parents[1]).as_posix())
    finally:
        probe.unlink()
    assert result.returncode != 0 and '1 failed' in text, text[-3000:]
    failed = subprocess.run([str(BIN / 'colcon'), 'test-result', '--verbose'], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=120)
    assert failed.returncode == 1, failed.stdout
    assert f'{count + 2} tests, 0 errors, 1 failure' in failed.stdout, failed.stdout
    assert 'test_fails' in failed.stdout, failed.stdout


def test_colcon_list_and_packages_select_work_as_on_a_ros_install(workspace):
    """colcon-common-extensions' verbs and options, as a ROS install's colcon has them: `colcon
    list` names both packages with their types, --packages-select picks one (list, build)."""
    ws, env, _ = workspace

    def colcon(*args):
        return subprocess.run([str(BIN / 'colcon'), *args], cwd=ws, env=env, capture_output=True,
                              text=True, timeout=900)
    listed = colcon('list')
    assert listed.returncode == 0, listed.stdout + listed.stderr
    rows = sorted(tuple(line.split('\t')) for line in listed.stdout.splitlines())
    assert rows == [('mo2mo_msgs', 'src/mo2mo_ros/mo2mo_msgs', '(ros.ament_cmake)'),
                    ('mo2mo_ros', 'src/mo2mo_ros/mo2mo_ros', '(ros.ament_python)')], listed.stdout
    names = colcon('list', '--names-only', '--packages-select', 'mo2mo_ros')
    assert names.stdout.split() == ['mo2mo_ros'], names.stdout + names.stderr
    order = colcon('list', '--names-only', '--topological-order')
    assert order.stdout.split() == ['mo2mo_msgs', 'mo2mo_ros'], order.stdout   # ros depends on msgs
    build = colcon('build', '--packages-select', 'mo2mo_ros')
    text = build.stdout + build.stderr
    assert build.returncode == 0, text[-3000:]
    assert 'Finished <<< mo2mo_ros' in text and 'mo2mo_msgs' not in text, text[-3000:]
    assert re.search(r'Summary: 1 package finished', text), text[-3000:]


def test_the_docs_pip_line_installs_the_manifests_pip_only_list():
    """docs/colcon.md's pip line on a ROS install holds every package package.xml names
    pip-only (no rosdep key): it left out foxglove-sdk, so live_view did not import."""
    manifest = (PACKAGE / 'package.xml').read_text()
    pip_only = re.search(r'pip-only:([^\n]*)', manifest).group(1)
    wanted = {name.strip() for name in pip_only.split(',') if name.strip()}
    assert {'mcap', 'foxglove-sdk'} <= wanted, pip_only
    lines = [line.split('#')[0].split() for line in (ROOT / 'docs' / 'colcon.md').read_text().splitlines()
             if line.startswith('pip install ')]
    assert len(lines) == 1, lines
    assert set(lines[0][2:]) == wanted, (lines[0], wanted)


def test_a_node_from_install_answers_and_stops_on_sigint(workspace, tmp_path):
    ws, env, _ = workspace
    share = ws / 'install/mo2mo_ros/share/mo2mo_ros'
    node_name = '/colcon_ws/sim_robot'   # a namespace of its own: no other test's robot answers for it
    params = yaml.safe_load((share / 'config/sim_follower.yaml').read_text())['/**/follower/sim_robot']
    params_file = tmp_path / 'sim.yaml'
    params_file.write_text(yaml.safe_dump({node_name: params}))
    executable = ws / 'install/mo2mo_ros/lib/mo2mo_ros/sim_robot'
    log_path = tmp_path / 'node.log'
    states = []
    with open(log_path, 'wb') as log:
        node = subprocess.Popen([str(executable), '--ros-args', '-r', '__ns:=/colcon_ws',
                                 '--params-file', str(params_file)], cwd=ws, stdout=log, stderr=subprocess.STDOUT,
                                env=dict(env, ROS_LOG_DIR=str(tmp_path / 'ros_log')), start_new_session=True)
        try:
            with NodeHarness() as ros:
                probe = ros.node('colcon_probe')
                probe.create_subscription(RobotState, '/colcon_ws/state', states.append, CONTROL_QOS)
                wait_until(lambda: states or node.poll() is not None, timeout=90.0,
                           what='a RobotState from the installed sim_robot')
            assert node.poll() is None, log_path.read_text()
        finally:
            if node.poll() is None:
                node.send_signal(signal.SIGINT)
            try:
                returncode = node.wait(30.0)
            except subprocess.TimeoutExpired:
                node.kill()
                returncode = node.wait()
    text = log_path.read_text(errors='replace')
    assert returncode == 0, f'sim_robot from install/ exited {returncode}:\n{text}'
    assert 'Traceback' not in text, text
    assert states, text
    np.testing.assert_allclose(states[0].position, params['ros__parameters']['home'], atol=1e-4)
