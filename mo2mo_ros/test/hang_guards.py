"""A pytest plugin: the suite cannot hang (the suite's conftest loads it; `pytest -p
hang_guards` with this folder on PYTHONPATH gives another suite the same).

- Every test gets a pytest-timeout of its budget scaled by how slowly this machine runs the
  robot loop when the test starts (testing/pace.py): @pytest.mark.hang_guard(seconds) is the
  budget on the reference machine (default DEFAULT_BUDGET_S). On a timeout the stacks of every
  thread are printed, the test fails and its teardown runs (the signal method), so what it
  started is stopped. A test's own @pytest.mark.timeout wins.
- Ctrl-C stops the suite even where SIGINT came in ignored (a shell without job control starts
  a background job so), and SIGTERM does what Ctrl-C does: KeyboardInterrupt in the test, whose
  with-blocks and fixtures then stop the node processes it started.
"""
from __future__ import annotations

import signal

import pytest

#: [s] a test's budget on the reference machine unless it says otherwise: above the longest
#: graph test (the lossy lockstep's two writings, 2.5 min idle here), so only a hang meets it
DEFAULT_BUDGET_S = 600.0


def _terminated(signum, frame):
    raise KeyboardInterrupt(f'signal {signum}')


def pytest_configure(config):
    config.addinivalue_line(
        'markers', "hang_guard(seconds): the test's budget on the reference machine "
        f'(default {DEFAULT_BUDGET_S:g} s), scaled by the loop rate measured when it starts')
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _terminated)


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    if item.get_closest_marker('timeout') is None:
        # (here, not at the top: mo2mo_ros.testing imports rclpy, which a collection or a unit
        # run need not load)
        from mo2mo_ros.testing import pace
        marker = item.get_closest_marker('hang_guard')
        budget = float(marker.args[0]) if marker is not None else DEFAULT_BUDGET_S
        item.add_marker(pytest.mark.timeout(pace.hang_guard(budget), method='signal'))
    yield
