"""The suite cannot hang (issue 29, item 9): a test that never ends fails on its hang guard
(scaled to the loop rate measured here) with the stacks printed and its teardown run; Ctrl-C
and SIGTERM stop the suite and the node processes a test started, even where SIGINT came in
ignored. Each case runs a real pytest in a subprocess over a test file written here."""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from mo2mo_ros.testing import pace, wait_until

#: [s] the outer bound of each case on the reference machine (the inner pytest's start-up:
#: rclpy, mujoco and torch imports, a few seconds; more on a busy machine)
OUTER_BUDGET_S = 60.0


#: the suite's folder: its plugin hang_guards.py
TESTS = Path(__file__).resolve().parents[1]


def run_pytest(tmp_path: Path, body: str, **popen) -> subprocess.Popen:
    test = tmp_path / 'test_inner.py'
    test.write_text(textwrap.dedent(body))
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        [str(TESTS)] + ([os.environ['PYTHONPATH']] if os.environ.get('PYTHONPATH') else []))}
    return subprocess.Popen(
        [sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-p', 'hang_guards',
         '--rootdir', str(tmp_path), '-c', os.devnull, str(test)],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
        **popen)


def test_a_test_that_never_ends_fails_on_its_guard_and_its_teardown_runs(tmp_path):
    inner = run_pytest(tmp_path, f'''
        import time
        import pytest

        @pytest.fixture
        def resource():
            yield
            open({str(tmp_path / 'torn_down')!r}, 'w').close()

        @pytest.mark.hang_guard(1.0)
        def test_waits_forever(resource):
            while True:          # a wait loop whose condition never comes, as a stalled graph
                time.sleep(0.01)
        ''')
    out, _ = inner.communicate(timeout=pace.hang_guard(OUTER_BUDGET_S))
    assert inner.returncode == 1, out
    assert 'Timeout' in out and 'test_waits_forever' in out, out
    assert (tmp_path / 'torn_down').exists(), 'the teardown did not run'


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # as a shell without job control starts `cmd &`


def test_ctrl_c_and_sigterm_stop_the_suite_and_the_node_it_started(tmp_path):
    for signum in (signal.SIGINT, signal.SIGTERM):
        pid_file = tmp_path / f'node_{signum}.pid'
        inner = run_pytest(tmp_path, f'''
            import time
            from mo2mo_ros.tools.processes import NodeProcess

            def test_runs_a_node_until_stopped():
                node = NodeProcess('sim_robot', ['-p', 'role:=follower'], {str(tmp_path / 'node.log')!r})
                try:
                    open({str(pid_file)!r}, 'w').write(str(node.process.pid))
                    while True:
                        time.sleep(0.05)
                finally:
                    node.stop()
            ''', preexec_fn=_ignore_sigint)
        wait_until(lambda: pid_file.exists() and pid_file.read_text(), pace.hang_guard(OUTER_BUDGET_S),
                   what='the inner test to start its node')
        node_pid = int(pid_file.read_text())
        time.sleep(0.5)
        inner.send_signal(signum)
        out, _ = inner.communicate(timeout=pace.hang_guard(OUTER_BUDGET_S))
        assert inner.returncode not in (0, None), out
        assert 'KeyboardInterrupt' in out or 'Interrupted' in out, out
        try:
            os.kill(node_pid, 0)
            alive = Path(f'/proc/{node_pid}').exists() and 'Z' not in Path(
                f'/proc/{node_pid}/stat').read_text().split()[2]
        except ProcessLookupError:
            alive = False
        assert not alive, f'node {node_pid} still runs after {signal.Signals(signum).name} of the suite'
