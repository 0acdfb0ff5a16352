"""motion_copy_system: the robot loop in one process, as rclcpp's component container hosts nodes.

    ros2 run mo2mo_ros motion_copy_system [--config-dir DIR] [--executor events|single]
                                          [--ros-args ...]      (default: events)

Hosts leader and follower sim_robot, bilateral_controller and operator: the same Node classes
as their own executables, each with its own parameters file (DIR/sim_leader.yaml, ...) and
namespace, on one executor in one thread. The nodes do not know they are composed: they talk
over the same topics, which observers (recorder, RViz) see as from separate processes; rmw
delivers between them inside the process.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys

from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from mo2mo_ros.nodes.bilateral_controller import BilateralControllerNode
from mo2mo_ros.nodes.common import run_node
from mo2mo_ros.nodes.operator import OperatorNode
from mo2mo_ros.nodes.sim_robot import SimRobotNode

CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'

# (component, class, parameters file, namespace)
COMPONENTS = (
    ('leader', SimRobotNode, 'sim_leader.yaml', '/leader'),
    ('follower', SimRobotNode, 'sim_follower.yaml', '/follower'),
    ('controller', BilateralControllerNode, 'bilateral_controller.yaml', '/'),
    ('operator', OperatorNode, 'operator.yaml', '/'),
)
NAMES = tuple(c[0] for c in COMPONENTS)


def compose(context=None, config_dir: Path | str = CONFIG_DIR,
            overrides: dict[str, dict] | None = None,
            ros_args: dict[str, list[str]] | None = None) -> list:
    """The nodes of the robot loop, constructed in order (not yet on an executor).

    overrides: {component: {parameter: value}} on top of its parameters file;
    ros_args: {component: [extra --ros-args, e.g. '-r', 'from:=to']}."""
    overrides, ros_args = overrides or {}, ros_args or {}
    unknown = (set(overrides) | set(ros_args)) - set(NAMES)
    if unknown:
        raise ValueError(f'unknown components {sorted(unknown)} (have {list(NAMES)})')
    nodes = []
    try:
        for name, node_class, params_file, namespace in COMPONENTS:
            params = Path(config_dir) / params_file
            if not params.is_file():
                raise FileNotFoundError(f'parameters file {params} of {name} not found')
            kwargs = {} if context is None else {'context': context}
            nodes.append(node_class(
                cli_args=['--ros-args', '--params-file', str(params), '-r', f'__ns:={namespace}',
                          *ros_args.get(name, [])],
                parameter_overrides=[Parameter(k, value=v)
                                     for k, v in overrides.get(name, {}).items()],
                **kwargs))
    except BaseException:
        for node in reversed(nodes):  # one refused to start (its parameters): none is left behind
            node.destroy_node()
        raise
    return nodes


def executor_class(name: str):
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor
    if name == 'single':
        return SingleThreadedExecutor
    raise ValueError(f"executor must be 'events' or 'single', not {name!r}")


def main(args=None):
    argv = list(sys.argv if args is None else args)
    own = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    parser = argparse.ArgumentParser(prog='motion_copy_system', description=__doc__.split('\n\n')[0])
    parser.add_argument('--config-dir', default=str(CONFIG_DIR), help='default: %(default)s')
    parser.add_argument('--executor', default='events', choices=('events', 'single'),
                        help="default: %(default)s (rclpy's EventsExecutor: 2.4x the periods/s "
                             'of the SingleThreadedExecutor here)')
    options = parser.parse_args(own)
    run_node(lambda: compose(config_dir=options.config_dir), argv,
             executor_class=executor_class(options.executor))


if __name__ == '__main__':
    main()
