"""What the verbs that talk to the graph share: a spinning client node, waits that say what they
wait for, names in the graph's namespace, messages as text."""
from __future__ import annotations

from contextlib import contextmanager
import importlib
import os
import sys
import time

from mo2mo_ros.cli.registry import CliError

#: How often a discovery wait looks again [s]
POLL_S = 0.05
#: [s] a wait for the graph that has found nothing says so after this long (and keeps waiting
#: for --timeout: the graph may be on another host, discovery may be slow)
NO_GRAPH_S = 5.0


def hint(args) -> str:
    """Where the graph is looked for, and what to do about it: the tail of a wait's error."""
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    ns = '' if args.ns.strip('/') == '' else f' --ns {args.ns}'
    return (f'is the graph up (`mo2mo up{ns}`) on ROS_DOMAIN_ID={domain}? '
            f'(--timeout {args.timeout:.0f} s: wait longer)')


def graph_on_this_host(args) -> bool:
    """Whether a process on this host holds the name of a node in the graph's namespace on this
    ROS_DOMAIN_ID (tools/claims.py: every mo2mo node claims its name while it runs)."""
    from mo2mo_ros.tools import claims
    return bool(claims.holders_under(claims.domain_id(), '/' + args.ns.strip('/')))


def no_graph(args) -> str:
    """The line for a graph that is not there."""
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    ns = '' if args.ns.strip('/') == '' else f' --ns {args.ns}'
    where = '' if args.ns.strip('/') == '' else f' in namespace {args.ns}'
    return f'no graph on ROS_DOMAIN_ID={domain}{where}: start one with `mo2mo up{ns}`'


#: the node names of a mo2mo graph (tools/claims.py: each claims its name while it runs)
GRAPH_NODES = ('bilateral_controller', 'operator', 'recorder', 'translator', 'sim_robot',
               'robot_loop', 'live_view')


def of_the_graph(client, servers) -> bool:
    """Whether every server (service or action client) is of a mo2mo graph node: its name is
    <node>/<leaf> with <node> one of GRAPH_NODES (a wait for another node says nothing early)."""
    from rclpy.action import ActionClient
    names = [c._action_name if isinstance(c, ActionClient) else c.srv_name for c in servers]
    return bool(names) and all(n.count('/') >= 2 and n.rsplit('/', 2)[-2] in GRAPH_NODES
                               for n in names)


def say_still_looking(args) -> None:
    """Said once a wait has found nothing for NO_GRAPH_S and no mo2mo node claims the namespace
    on this host. Only said: a graph composed in-process (NodeHarness, a user's own) or on
    another host claims nothing here, so the wait goes on for --timeout."""
    print(f'mo2mo: {no_graph(args)}? none seen in {NO_GRAPH_S:.0f} s and no mo2mo node claims '
          f'it on this host; still looking (--timeout {args.timeout:.0f} s)', file=sys.stderr,
          flush=True)


@contextmanager
def session(args, what: str = 'cli'):
    """A GraphClient (client/console.py) spinning on its own thread in the graph's namespace."""
    from rclpy.executors import SingleThreadedExecutor

    from mo2mo_ros.client.console import console
    with console(name=f'mo2mo_{what}_{os.getpid()}', namespace=args.ns, isolate=False,
                 ros_args=args.ros_args, ros_signal_handlers=False,
                 executor_class=SingleThreadedExecutor) as client:
        yield client


def wait_for(args, client, *servers) -> None:
    """Every service / action client in servers matched within --timeout; else one line naming
    the first missing and what to check. For a mo2mo graph's own servers (of_the_graph), a line
    on stderr after NO_GRAPH_S that none is seen yet (say_still_looking)."""
    ours = of_the_graph(client, servers)
    start = time.monotonic()
    try:
        if ours and args.timeout > NO_GRAPH_S and not graph_on_this_host(args):
            try:
                client.wait_for(NO_GRAPH_S, *servers)
                return
            except TimeoutError:
                say_still_looking(args)
        client.wait_for(max(0.0, args.timeout - (time.monotonic() - start)), *servers)
    except TimeoutError as error:
        raise CliError(f'{error}: {hint(args)}') from None


def wait_status(args, client, patient: bool = False):
    """The controller's latched ~/status (LoopStatus) within --timeout (after NO_GRAPH_S, a line
    that none is seen yet). patient: the user asked to wait for a graph (status --wait): the
    whole --timeout, quietly."""
    start = time.monotonic()
    deadline = start + args.timeout
    said = patient
    while client.watch.status is None:
        if not said and time.monotonic() - start > NO_GRAPH_S:
            if not graph_on_this_host(args):      # looked at only when the wait is long
                say_still_looking(args)
            said = True
        if time.monotonic() > deadline:
            raise CliError(f'no {client.watch.status_topic} after {args.timeout:.0f} s: '
                           + hint(args))
        time.sleep(POLL_S)
    return client.watch.status


def resolve(args, name: str) -> str:
    """A topic / node name as given (absolute) or relative to the graph's namespace."""
    if name.startswith('/'):
        return name
    return ('/' + args.ns.strip('/')).rstrip('/') + '/' + name


def topic_type(args, node, topic: str) -> str:
    """The type of a topic with a publisher, once discovered (within --timeout)."""
    deadline = time.monotonic() + args.timeout
    while True:
        types = dict(node.get_topic_names_and_types())
        if topic in types and node.count_publishers(topic):
            return types[topic][0]
        if time.monotonic() > deadline:
            raise CliError(f'no publisher of {topic} after {args.timeout:.0f} s '
                           f'(`mo2mo topics` lists them): {hint(args)}')
        time.sleep(POLL_S)


def message_class(type_name: str):
    """'sensor_msgs/msg/JointState' -> the class."""
    try:
        package, kind, name = type_name.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ValueError, ImportError, AttributeError):
        raise CliError(f'message type {type_name} is not installed here') from None


def subscriber_qos(node, topic: str):
    """A QoS that matches every publisher of topic: transient local when all offer it (a latched
    status), best effort when any is best effort."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    infos = node.get_publishers_info_by_topic(topic)
    latched = bool(infos) and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                  for i in infos)
    best_effort = any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
    return QoSProfile(
        depth=10, reliability=(ReliabilityPolicy.BEST_EFFORT if best_effort
                               else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE))


def to_plain(value):
    """A ROS message (or field value) as plain Python: dicts, lists, numbers, strings."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: to_plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if hasattr(value, 'tolist'):                  # numpy arrays of numeric fields
        return value.tolist()
    if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
        return [to_plain(v) for v in value]
    if isinstance(value, bytes):
        return list(value)
    return value


def to_yaml(value) -> str:
    import yaml
    return yaml.safe_dump(to_plain(value), sort_keys=False, allow_unicode=True,
                          default_flow_style=None, width=100).rstrip()
