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
#: for --timeout: the graph may be on another host, discovery may be slow): with the process's
#: start, the line comes within 5 s of the command (issue 30); discovery on one host takes
#: 0.2-0.7 s, or up to 2.7 s when a peer's next announcement is waited for (tools/claims.py)
NO_GRAPH_S = 4.0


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
    return names_of_the_graph([c._action_name if isinstance(c, ActionClient) else c.srv_name
                               for c in servers])


def names_of_the_graph(names) -> bool:
    """of_the_graph on the servers' names."""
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


#: [s] a daemon that does not answer a ping within this is passed by (the verb goes direct)
DAEMON_PING_S = 2.0


def through_daemon(args) -> bool:
    """Whether this verb asks the graph daemon (cli/daemon.py): not --no-daemon, and one for
    this environment's key answers. Where none answers, one is started for the next calls
    (daemon.autostart, as ros2cli's verbs do) and this call goes direct."""
    from mo2mo_ros.cli import daemon
    if daemon.disabled(args):
        return False
    answer = daemon.ping(DAEMON_PING_S)
    if answer is None:
        daemon.autostart(args)
        return False
    return answer.get('key') == daemon.key()


def either(args, body, mutates: bool = False):
    """body(True): the verb through the daemon, where one answers; body(False): direct, also
    when the daemon is gone before a request reached it (DaemonUnavailable), and, for a verb
    that changes nothing, when it took a request and did not answer (DaemonLost) or refused it
    (DaemonRefused: a daemon of another version). A verb that changes something is not sent
    twice: a request the daemon took and did not answer is an error saying so."""
    from mo2mo_ros.cli import daemon
    if through_daemon(args):
        try:
            return body(True)
        except daemon.DaemonUnavailable:
            pass
        except (daemon.DaemonLost, daemon.DaemonRefused) as lost:
            if mutates:
                raise CliError(f'{lost}: what was asked may be done; check it (`mo2mo daemon '
                               'stop`, or --no-daemon: ask the graph directly)') from None
    return body(False)


def srv_type_name(srv_class) -> str:
    """std_srvs.srv.Trigger -> 'std_srvs/srv/Trigger'."""
    return f'{srv_class.__module__.split(".")[0]}/srv/{srv_class.__name__}'


def daemon_call(args, service: str, srv_class, request, timeout: float = 60.0,
                wait: float | None = None):
    """The response of service (a srv_class) to request, through the daemon: it waits for the
    service within --timeout (wait: instead) as wait_for does (after NO_GRAPH_S, a line that
    none is seen yet), then for the answer within timeout [s]."""
    from mo2mo_ros.cli import daemon
    wait = args.timeout if wait is None else wait
    start = time.monotonic()

    def ask(seconds: float):
        reply = daemon.request('call', seconds + timeout + daemon.ANSWER_MARGIN_S,
                               service=service, type=srv_type_name(srv_class),
                               request=to_plain(request), wait=seconds, timeout=timeout)
        return from_plain(srv_class.Response, reply['response'])
    try:
        if names_of_the_graph([service]) and wait > NO_GRAPH_S and not graph_on_this_host(args):
            try:
                return ask(NO_GRAPH_S)
            except daemon.DaemonRefused as refused:
                if refused.kind != 'no_service':
                    raise
                say_still_looking(args)
        return ask(max(0.0, wait - (time.monotonic() - start)))
    except daemon.DaemonRefused as refused:
        if refused.kind == 'no_service':
            raise CliError(f'no service {service} after {wait:.0f} s: {hint(args)}') from None
        raise CliError(f'{service}: {refused}') from None


@contextmanager
def caller(args, what: str, via_daemon: bool):
    """call(service, srv_class, request) -> its response: through the daemon, or from a
    session of this process (each service waited for with wait_for on its first call)."""
    if via_daemon:
        yield lambda service, srv_class, request: daemon_call(args, service, srv_class, request)
        return
    with session(args, what) as client:
        clients = {}

        def call(service, srv_class, request):
            if service not in clients:
                clients[service] = client.create_client(srv_class, service)
                wait_for(args, client, clients[service])
            return client.call(clients[service], request)
        yield call


def daemon_status(args, patient: bool = False, clock: bool = True, window: float = 1.0) -> dict:
    """wait_status through the daemon: its answer ({'status': LoopStatus as a dict, and with
    clock the /clock samples [[wall s, ns]] over window s, 'clock_wait', 'nodes'})."""
    from mo2mo_ros.cli import daemon
    start = time.monotonic()
    namespace = '/' + args.ns.strip('/')

    def ask(wait: float) -> dict:
        return daemon.request('status', wait + window + 2 + daemon.ANSWER_MARGIN_S,
                              ns=namespace, wait=wait, ready=patient, clock=clock,
                              window=window)
    first = args.timeout if patient else min(args.timeout, NO_GRAPH_S)
    reply = ask(first)
    if reply['status'] is None and first < args.timeout:
        if not graph_on_this_host(args):
            say_still_looking(args)
        reply = ask(max(0.0, args.timeout - (time.monotonic() - start)))
    if reply['status'] is None:
        from mo2mo_ros.client.watch import status_topic
        raise CliError(f'no {status_topic(args.ns)} after {args.timeout:.0f} s: ' + hint(args))
    return reply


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


def _element_class(type_name: str):
    """'sequence<rcl_interfaces/Parameter>', 'pkg/Name[3]', 'pkg/Name' -> the message class, or
    None for a primitive (or a sequence of them)."""
    inner = type_name.removeprefix('sequence<').split('>')[0].split('[')[0].split(',')[0]
    if '/' not in inner:
        return None
    package, name = inner.split('/')[0], inner.split('/')[-1]
    return message_class(f'{package}/msg/{name}')


def from_plain(message_class_, value):
    """The message of message_class_ whose fields are the plain dict value (to_plain's inverse;
    fields left out keep their defaults). ValueError naming a field that is not the type's."""
    message = message_class_()
    if not isinstance(value, dict):
        raise ValueError(f'{message_class_.__name__}: expected its fields as an object')
    fields = message_class_.get_fields_and_field_types()
    for name, field_value in value.items():
        if name not in fields:
            raise ValueError(f'{message_class_.__name__} has no field {name!r}')
        element = _element_class(fields[name])
        if element is None:
            if fields[name] == 'octet':               # to_plain: bytes -> [int]
                field_value = bytes(field_value)
            elif 'octet' in fields[name]:              # a sequence / array: [bytes] -> [[int]]
                field_value = [bytes(v) if isinstance(v, list) else bytes([v])
                               for v in field_value]
            setattr(message, name, field_value)
        elif isinstance(field_value, list):
            setattr(message, name, [from_plain(element, v) for v in field_value])
        else:
            setattr(message, name, from_plain(element, field_value))
    return message


def to_yaml(value) -> str:
    import yaml
    return yaml.safe_dump(to_plain(value), sort_keys=False, allow_unicode=True,
                          default_flow_style=None, width=100).rstrip()
