"""Every executable resolves as `ros2 run` resolves it and starts, serves and stops cleanly.

ros2_run_path() finds <prefix>/lib/<package>/<executable> through the ament index as ros2 run
does; each node is started there as a subprocess with the --ros-args a user passes, then
interrupted with SIGINT and must exit 0.
"""
import os
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
import importlib.metadata
import pytest

from mo2mo_ros.testing import NodeHarness, wait_until
from mo2mo_ros.tools.processes import NodeProcess, ros2_run_path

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
    'live_view': (['--params-file', str(CONFIG / 'live_view.yaml'), '-p', 'port:=0'],
                  '/live_view'),
    'robot_loop': ([], '/robot_loop'),   # the composed loop, its parameters from config/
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
    # logger name of the node: what its own log lines carry (nodes of earlier tests may still be
    # in the DDS graph for a moment, so the graph alone does not prove this process is up)
    logger = node_name.lstrip('/').replace('/', '.')
    node = NodeProcess(executable, ros_args, tmp_path / 'node.log',
                       env=dict(os.environ, MO2MO_OUTPUT_DIR=str(tmp_path)))
    try:
        with NodeHarness() as ros:
            probe = ros.node('executable_probe')
            wait_until(lambda: f'[{logger}]' in node.log_tail(50) or not node.alive(),
                       timeout=60.0, what=f'{executable} to log as {logger}')
            assert node.alive(), node.log_tail()
            wait_until(lambda: node_name in {
                (ns.rstrip('/') + '/' + n) for n, ns in probe.get_node_names_and_namespaces()},
                timeout=30.0, what=f'{node_name} to join the graph')
    finally:
        returncode = node.stop(timeout=20.0)
    text = node.log_tail(200)
    assert returncode == 0, f'{executable} exited {returncode}:\n{text}'
    assert 'Traceback' not in text, text
