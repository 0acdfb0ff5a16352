"""The suite's kinds (kinds.py, docs/testing.md): a unit test that starts a process or initialises
rclpy fails, even when it catches the refusal, naming the table; a graph test may do both; a test
with no kind stops the collection. Each case runs a real pytest in a subprocess over a test file
written here, with the plugin loaded as the suite loads it."""
from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ElementTree

from mo2mo_ros.testing import pace

#: the suite's folder: its plugins kinds.py and import_hooks.py
TESTS = Path(__file__).resolve().parent
#: [s] the inner pytest on the reference machine (its start-up and rclpy's import: seconds)
OUTER_BUDGET_S = 60.0


def run_pytest(tmp_path: Path, body: str) -> subprocess.CompletedProcess:
    test = tmp_path / 'test_inner.py'
    test.write_text(textwrap.dedent(body))
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        [str(TESTS)] + ([os.environ['PYTHONPATH']] if os.environ.get('PYTHONPATH') else []))}
    return subprocess.run(
        [sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-p', 'kinds',
         '-W', 'ignore::pytest.PytestUnknownMarkWarning', '--rootdir', str(tmp_path),
         '-c', os.devnull, f'--junitxml={tmp_path / "report.xml"}', str(test)],
        cwd=tmp_path, capture_output=True, text=True, env=env,
        timeout=pace.hang_guard(OUTER_BUDGET_S))


def test_a_unit_test_that_starts_a_process_or_rclpy_fails_and_a_graph_test_may(tmp_path):
    inner = run_pytest(tmp_path, '''
        import subprocess
        import sys

        import pytest

        pytestmark = pytest.mark.unit

        def test_starts_a_process():
            subprocess.run([sys.executable, '-c', 'pass'], check=True)

        def test_starts_a_process_and_hides_it():
            try:
                subprocess.run([sys.executable, '-c', 'pass'], check=True)
            except Exception:
                pass

        def test_initialises_rclpy():
            import rclpy
            rclpy.init()
            rclpy.shutdown()

        def test_computes():
            assert sum(range(4)) == 6

        @pytest.mark.graph
        def test_graph_starts_a_process_and_rclpy():
            subprocess.run([sys.executable, '-c', 'pass'], check=True)
            import rclpy
            rclpy.init()
            rclpy.shutdown()
        ''')
    out = inner.stdout + inner.stderr
    assert inner.returncode == 1, out
    failed = {case.get('name'): failure.get('message', '')
              for case in ElementTree.parse(tmp_path / 'report.xml').iter('testcase')
              for failure in case.iter('failure')}
    assert sorted(failed) == ['test_initialises_rclpy', 'test_starts_a_process',
                              'test_starts_a_process_and_hides_it'], out
    for test, what in (('test_starts_a_process', 'started a process (subprocess.Popen'),
                       ('test_starts_a_process_and_hides_it', 'started a process (subprocess.Popen'),
                       ('test_initialises_rclpy', 'initialised a ROS context')):
        assert f'test_inner.py::{test} is a unit test and {what}' in failed[test], out
        assert 'give it kind graph in test/kinds.py (TESTS)' in failed[test], out
    assert '3 failed, 2 passed' in out, out


def test_a_test_without_a_kind_stops_the_collection(tmp_path):
    inner = run_pytest(tmp_path, '''
        def test_anything():
            pass
        ''')
    out = inner.stdout + inner.stderr
    assert inner.returncode == 4, out        # pytest's usage error: nothing ran
    assert 'no kind; add it to MODULES in test/kinds.py' in out, out
