"""Every executable resolves as `ros2 run` resolves it and starts, serves and stops cleanly.

ros2_run_path() finds <prefix>/lib/<package>/<executable> through the ament index as ros2 run
does; each node is started there as a subprocess with the --ros-args a user passes, then
interrupted with SIGINT and must exit 0.
"""
import os
from pathlib import Path
import signal
import subprocess
import time

from ament_index_python.packages import get_package_share_directory
import importlib.metadata
import pytest

from mo2mo_ros.testing import NodeHarness, wait_until
from mo2mo_ros.tools.processes import ros2_run_path

CONFIG = Path(__file__).resolve().parents[1] / 'config'

# executable -> (extra ros args, fully qualified node name it must bring up)
NODES = {
    'sim_robot': (['-r', '__ns:=/follower', '--params-file', str(CONFIG / 'sim_follower.yaml')],
                  '/follower/sim_robot'),
    'bilateral_controller': (['--params-file', str(CONFIG / 'bilateral_controller.yaml')],
                             '/bilateral_controller'),
    'operator': (['--params-file', str(CONFIG / 'operator.yaml')], '/operator'),
    'recorder': (['--params-file', str(CONFIG / 'recorder.yaml')], '/recorder'),
    'translator': (['--params-file', str(CONFIG / 'translator.yaml')], '/translator'),
}


def declared_executables():
    return sorted(ep.name for ep in importlib.metadata.distribution('mo2mo_ros').entry_points
                  .select(group='console_scripts'))


def test_package_is_in_the_ament_index():
    share = Path(get_package_share_directory('mo2mo_ros'))
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'bilateral_controller.yaml').is_file()


def test_every_declared_executable_is_where_ros2_run_looks():
    names = declared_executables()
    assert set(NODES) <= set(names)
    for name in names:
        path = ros2_run_path('mo2mo_ros', name)
        assert path.is_file() and os.access(path, os.X_OK)


@pytest.mark.parametrize('executable', sorted(NODES))
def test_node_executable_starts_and_exits_cleanly_on_sigint(executable, tmp_path):
    ros_args, node_name = NODES[executable]
    env = dict(os.environ, MO2MO_OUTPUT_DIR=str(tmp_path))
    process = subprocess.Popen(
        [str(ros2_run_path('mo2mo_ros', executable)), '--ros-args', *ros_args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, cwd=tmp_path)
    try:
        with NodeHarness() as ros:
            probe = ros.node('executable_probe')
            wait_until(lambda: node_name in {
                (ns.rstrip('/') + '/' + n) for n, ns in probe.get_node_names_and_namespaces()},
                timeout=30.0, what=f'{node_name} to join the graph')
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    text = output.decode(errors='replace')
    assert process.returncode == 0, f'{executable} exited {process.returncode}:\n{text}'
    assert 'Traceback' not in text, text
