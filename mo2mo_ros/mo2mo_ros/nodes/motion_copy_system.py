"""motion_copy_system: the robot loop in one process, as rclcpp's component container hosts nodes.

    ros2 run mo2mo_ros motion_copy_system [--config-dir DIR] [--executor events|single]
                                          [--namespace NS] [--no-clock] [--ros-args ...]

Hosts leader and follower sim_robot, bilateral_controller and operator: the same Node classes
as their own executables, each with its own parameters file (DIR/sim_leader.yaml, ...) and
namespace, on one executor in one thread. The nodes do not know they are composed: they talk
over the same topics, which observers (recorder, RViz) see as from separate processes; rmw
delivers between them inside the process.

--namespace /pair2 (or --ros-args -r __ns:=/pair2) moves the whole robot pair: the sims run in
/pair2/leader and /pair2/follower, the controller and operator in /pair2, so every topic, service
and action is under /pair2 (/pair2/leader/state, /pair2/motion/leader, /pair2/operator/write) and
another pair can share the graph. /clock stays global: a second pair in the graph starts with
--no-clock (its follower's publish_clock false).
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys

from rclpy.exceptions import InvalidNamespaceException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.validate_namespace import validate_namespace
import yaml

from mo2mo_ros.core import paths
from mo2mo_ros.nodes.bilateral_controller import BilateralControllerNode
from mo2mo_ros.nodes.common import PERIOD_FILE, run_node
from mo2mo_ros.nodes.layout import GRAPH
from mo2mo_ros.nodes.operator import OperatorNode
from mo2mo_ros.nodes.sim_robot import SimRobotNode

# (component, class, parameters file, namespace within the pair's): the robot loop of
# nodes/layout.GRAPH, each with the Node class its executable runs
CLASSES = {'sim_robot': SimRobotNode, 'bilateral_controller': BilateralControllerNode,
           'operator': OperatorNode}
COMPONENTS = tuple((spec.name, CLASSES[spec.executable], spec.params_file, spec.namespace)
                   for spec in GRAPH if spec.robot_loop)
NAMES = tuple(c[0] for c in COMPONENTS)



def pair_namespace(namespace: str, component_namespace: str) -> str:
    """A component's namespace in the pair's: /pair2 + /leader -> /pair2/leader."""
    namespace = '/' + namespace.strip('/')
    try:
        validate_namespace(namespace)
    except InvalidNamespaceException as error:
        raise ValueError(f'namespace {namespace!r}: {error}') from None
    return (namespace.rstrip('/') + component_namespace).rstrip('/') or '/'


def section_node(key: str) -> str:
    """The node a parameters-file section names, without a leading '/**' (any namespace above
    it, as the shipped files are keyed: /**/leader/sim_robot): '/leader/sim_robot'."""
    name = '/' + key.strip('/')
    return name[3:] if name.startswith('/**/') else name


def file_parameters(path: Path, namespace: str) -> list[Parameter]:
    """What a parameters file sets for its component, the node in `namespace` (in the root pair):
    its '/**' section, then its node's ('/**/leader/sim_robot:', 'operator:'). rcl matches the
    shipped files' '/**/' keys in any pair's namespace too (/pair2/leader/sim_robot); compose()
    reads them here because it gives its nodes parameters, not files. Values as PyYAML reads
    them, as test_parameters compares them with the code's defaults (floats with a dot: 1.0e-6)."""
    try:
        sections = yaml.safe_load(path.read_text()) or {}
        keys = [key for key in sections if key == '/**'] + [
            key for key in sections if key != '/**'
            and section_node(key).rsplit('/', 1)[0] == namespace.rstrip('/')]
        if not keys:
            raise ValueError(f'no section for a node in {namespace} (have {list(sections)})')
        values = {}
        for key in keys:
            values.update(_flat(sections[key]['ros__parameters']))
        return [Parameter(name, value=value) for name, value in values.items()]
    except (yaml.YAMLError, KeyError, AttributeError, TypeError) as error:
        raise ValueError(f'parameters file {path}: {error!r}') from None
    except ValueError as error:
        raise ValueError(f'parameters file {path}: {error}') from None


def period_parameters(config_dir: Path | str, namespace: str) -> list[Parameter]:
    """control_period from config_dir's PERIOD_FILE (none when it has none: the code default)."""
    path = Path(config_dir) / PERIOD_FILE
    return file_parameters(path, namespace) if path.is_file() else []


def _flat(values: dict, prefix: str = '') -> dict:
    """{'a': {'b': 1}} -> {'a.b': 1}, as rcl names nested parameters."""
    flat = {}
    for name, value in values.items():
        if isinstance(value, dict):
            flat.update(_flat(value, f'{prefix}{name}.'))
        else:
            flat[f'{prefix}{name}'] = value
    return flat


def compose(context=None, config_dir: Path | str | None = None,
            overrides: dict[str, dict] | None = None,
            ros_args: dict[str, list[str]] | None = None, namespace: str = '/',
            driven: bool = False, operator: bool = True) -> list:
    """The nodes of the robot loop, constructed in order (not yet on an executor).

    config_dir: the folder of the parameters files (None: the package's, core/paths.config_dir);
    overrides: {component: {parameter: value}} on top of its parameters file;
    ros_args: {component: [extra --ros-args, e.g. '-r', 'from:=to']} (parameters: overrides);
    namespace: the pair's (/pair2: the sims in /pair2/leader, /pair2/follower, the rest in /pair2);
    driven: for a loop owner that calls them directly (nodes/robot_loop.py), not over topics;
    operator: False leaves the operator out."""
    overrides, ros_args = overrides or {}, ros_args or {}
    unknown = (set(overrides) | set(ros_args)) - set(NAMES)
    if unknown:
        raise ValueError(f'unknown components {sorted(unknown)} (have {list(NAMES)})')
    folder = paths.config_dir() if config_dir is None else Path(config_dir)
    nodes = []
    try:
        for name, node_class, params_file, component_namespace in COMPONENTS:
            if name == 'operator' and not operator:
                continue
            params = folder / params_file
            if not params.is_file():
                raise FileNotFoundError(f'parameters file {params} of {name} not found')
            kwargs = {} if context is None else {'context': context}
            if driven:
                kwargs['driven'] = True
            nodes.append(node_class(
                cli_args=['--ros-args', '-r',
                          f'__ns:={pair_namespace(namespace, component_namespace)}',
                          *ros_args.get(name, [])],
                parameter_overrides=period_parameters(folder, component_namespace)
                + file_parameters(params, component_namespace) + [
                    Parameter(k, value=v) for k, v in overrides.get(name, {}).items()],
                **kwargs))
    except BaseException:
        for node in reversed(nodes):  # one refused to start (its parameters): none is left behind
            node.destroy_node()
        raise
    return nodes


def ros_args_namespace(argv: list[str]) -> str | None:
    """NS of `--ros-args -r __ns:=NS`: rcl gives it to every node, where each component's own
    namespace (/leader, ...) takes precedence; compose() puts the pair in it instead."""
    args = argv[argv.index('--ros-args') + 1:] if '--ros-args' in argv else []
    found = [value.split(':=', 1)[1] for flag, value in zip(args, args[1:])
             if flag in ('-r', '--remap') and value.startswith('__ns:=')]
    return found[-1] if found else None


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
    parser.add_argument('--config-dir', default=str(paths.config_dir()), help='default: %(default)s')
    parser.add_argument('--executor', default='events', choices=('events', 'single'),
                        help="default: %(default)s (rclpy's EventsExecutor: 2.4x the periods/s "
                             'of the SingleThreadedExecutor here)')
    parser.add_argument('--namespace', default=None,
                        help='the pair\'s namespace, e.g. /pair2 (default: that of --ros-args -r '
                             '__ns:=NS, else /)')
    parser.add_argument('--no-clock', action='store_true',
                        help="the follower does not publish /clock (a second pair in the graph)")
    options = parser.parse_args(own)
    remapped = ros_args_namespace(argv)
    if options.namespace and remapped and options.namespace.strip('/') != remapped.strip('/'):
        parser.error(f'--namespace {options.namespace} and -r __ns:={remapped} differ')
    namespace = options.namespace or remapped or '/'
    overrides = {'follower': {'publish_clock': False}} if options.no_clock else {}
    run_node(lambda: compose(config_dir=options.config_dir, overrides=overrides,
                             namespace=namespace),
             argv, executor_class=executor_class(options.executor))


if __name__ == '__main__':
    main()
