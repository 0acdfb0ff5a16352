import gc
import os
import tempfile

from mo2mo_ros.client.environment import isolated_ros_environment
import pytest

from import_hooks import when_imported

# torch's intra-op threads thrash on a busy 2-core machine (7-9x slower per batch than one): set
# when torch is first imported, by whichever test module or test needs it (none: never imported)
when_imported('torch', lambda torch: torch.set_num_threads(1))

# One private localhost DDS domain for the whole test run (subprocesses inherit it).
DOMAIN_ID = isolated_ros_environment(int(os.environ['MO2MO_TEST_DOMAIN_ID'])
                                     if 'MO2MO_TEST_DOMAIN_ID' in os.environ else None)
os.environ.setdefault('ROS_LOG_DIR', os.path.join(tempfile.gettempdir(), 'mo2mo_test_ros_logs'))


def pytest_collection_finish(session):
    """What the test modules' imports made (torch, rclpy, mujoco: millions of objects) is kept
    out of the collector's sight: a full collection, which stops the in-process graph's executor
    too, then scans only what the tests made (as nodes.common.run_node does for a node's
    process)."""
    gc.freeze()


@pytest.fixture
def ros():
    """A NodeHarness: real nodes spinning in-process on a background executor."""
    from mo2mo_ros.testing import NodeHarness
    with NodeHarness() as harness:
        yield harness


# the hang guard on every test, and Ctrl-C / SIGTERM that stop the suite (hang_guards.py); every
# test's kind, unit, graph or repo, and the guard that a unit test starts no graph (kinds.py);
# $MO2MO_NO_DAEMON=1 for every test (a module opts in with daemon_allowed) and, at the end, every
# graph daemon of the run stopped (daemon_guard.py): plugins of the tests (pytest is a
# test_depend, not a dependency of the package)
pytest_plugins = ['hang_guards', 'kinds', 'daemon_guard']
