"""The graph daemon (`python -m mo2mo_ros.cli.daemon_server`; `mo2mo daemon start`): one rclpy
node, hidden (_mo2mo_daemon_<pid>), that stays on the domain and answers the verbs' graph
queries over the Unix socket of cli/daemon.py, as ros2cli's daemon does over XML-RPC:

  ping                               {pid, key, since, requests}
  nodes    settle, timeout           the graph's nodes, once unchanged for settle s
  topics   settle, timeout           {name: [types, publishers, subscribers]}, the same
  node_info name, include_hidden, settle, timeout   node.endpoints() of that node
  status   ns, wait, ready, window   the controller's latched ~/status, /clock samples over
                                     the last window s, the nodes
  call     service, type, request, wait, timeout    a service call forwarded: its response
  shutdown                           exits (as SIGTERM / SIGINT do)

Requests and answers are JSON (cli/daemon.py), read as data: an op or type it does not know is
refused, a message type is imported by name only from its package's .srv / .msg module.
It exits after IDLE_S without a request, or once its domain has shown no node but its own for
ALONE_S (and no request came meanwhile; $MO2MO_DAEMON_ALONE_S, read at its start, sets another):
a graph stopped leaves no daemon for long. Its socket appears once its node is up (a verb that
comes while it starts finds none and goes direct at once, not waiting on a half-started one).
"""
from __future__ import annotations

from collections import deque
import json
import os
import re
import signal
import socketserver
import sys
import threading
import time

from mo2mo_ros.cli import daemon

#: [s] without a request, the daemon exits (ros2cli's: 2 h)
IDLE_S = 2 * 3600.0
#: [s] the domain showing no node but the daemon's for this long, and no request meanwhile: exit
ALONE_S = 60.0
#: $MO2MO_DAEMON_ALONE_S: ALONE_S for the daemon started with it (seconds > 0; a test's graph
#: that stops, a shared machine that wants its daemons gone sooner)
ALONE_ENV = 'MO2MO_DAEMON_ALONE_S'
#: [s] how often the daemon looks whether the graph changed (a settle counts from it)
LOOK_S = 0.2
#: [s] /clock is followed for this long after the last status request (a status answers from
#: what it holds; not followed otherwise: at the loop's rate, it costs CPU)
CLOCK_LEASE_S = 120.0
#: a verb's own node (cli/ros.session: mo2mo_<verb>_<pid>)
CLI_NODE = re.compile(r'^(/.*)?/mo2mo_[a-z_]+_[0-9]+$')
#: a name of that node's own (its parameter services: /mo2mo_status_123/get_parameters)
CLI_NAME = re.compile(r'/mo2mo_[a-z_]+_[0-9]+/')
#: [s] the /clock samples kept
CLOCK_KEEP_S = 30.0


def alone_s(environ=os.environ) -> float:
    """ALONE_S, or $MO2MO_DAEMON_ALONE_S where it gives seconds > 0 (ValueError otherwise)."""
    given = environ.get(ALONE_ENV, '').strip()
    if not given:
        return ALONE_S
    try:
        value = float(given)
    except ValueError:
        value = -1.0
    if not 0 < value < float('inf'):
        raise ValueError(f'${ALONE_ENV}={given!r}: give seconds > 0 (unset: {ALONE_S:g})')
    return value


class Refused(Exception):
    def __init__(self, message: str, kind: str = 'error'):
        super().__init__(message)
        self.kind = kind


def _seconds(request: dict, name: str, default: float, most: float = 86_400.0) -> float:
    value = request.get(name, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= most:
        raise Refused(f'{name}: give seconds, 0 to {most:g}', 'bad')
    return float(value)


def _text(request: dict, name: str) -> str:
    value = request.get(name)
    if not isinstance(value, str) or not value:
        raise Refused(f'{name}: give a non-empty string', 'bad')
    return value


class GraphDaemon:
    """The node, its spinner, the graph's last change, and the answers to each op."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(args=['mo2mo_daemon'], signal_handler_options=SignalHandlerOptions.NO)
        self.rclpy = rclpy
        self.node = rclpy.create_node(f'{daemon.NAME_PREFIX}_{os.getpid()}')
        self.own = '/' + self.node.get_name()
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.lock = threading.Lock()           # creating entities, the caches below
        self.since = time.time()
        self.last_request = time.monotonic()
        self.requests = 0
        self.last_change = time.monotonic()
        self.signature = None
        self.alone_since: float | None = time.monotonic()
        self.alone_s = alone_s()
        self.statuses: dict[str, list] = {}     # topic -> [the latest LoopStatus or None]
        self.clients: dict[tuple[str, str], object] = {}
        self.clock = None                       # the /clock subscription while leased
        self.clock_samples: deque = deque()
        self.clock_leased_until = 0.0
        self.clock_since = 0.0
        self.status_subscription('/')          # the root pair's, matched before it is asked
        self.service_client('/bilateral_controller/estop', 'std_srvs/srv/Trigger')   # and its
        # e-stop: `mo2mo estop` asks a daemon only where it answers at once
        self.threads = [threading.Thread(target=self._spin, daemon=True),
                        threading.Thread(target=self._look, daemon=True)]
        for thread in self.threads:
            thread.start()

    # -- the background ------------------------------------------------------------------

    def _spin(self) -> None:
        while not self.stop.is_set() and self.rclpy.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def others(self) -> list[str]:
        from mo2mo_ros.cli.introspect import full_name
        return sorted(n for n in (full_name(ns, name) for name, ns in
                                  self.node.get_node_names_and_namespaces()) if n != self.own)

    def _look(self) -> None:
        """The graph's signature every LOOK_S: when it last changed, whether it is empty."""
        while not self.stop.wait(LOOK_S):
            try:
                topics = sorted((k, tuple(v)) for k, v in self.node.get_topic_names_and_types()
                                if not CLI_NAME.search(k))
                services = sorted((k, tuple(v)) for k, v in
                                  self.node.get_service_names_and_types()
                                  if not CLI_NAME.search(k))
                others = self.others()
            except Exception:   # noqa: BLE001 - rclpy shutting down under it
                continue
            # a verb's own node coming and going (mo2mo_<verb>_<pid>, --no-daemon or another
            # user's) and its parameter services change nothing of the graph: they would make
            # every answer wait a settle
            signature = (topics, services, [n for n in others if not CLI_NODE.match(n)])
            now = time.monotonic()
            if signature != self.signature:
                self.signature, self.last_change = signature, now
            self.alone_since = (self.alone_since or now) if not others else None
            with self.lock:
                if self.clock is not None and now > self.clock_leased_until:
                    self.node.destroy_subscription(self.clock)
                    self.clock = None
                    self.clock_samples.clear()

    def should_exit(self) -> str | None:
        now = time.monotonic()
        if now - self.last_request > IDLE_S:
            return f'no request for {IDLE_S:.0f} s'
        if (self.alone_since is not None and now - self.alone_since > self.alone_s
                and now - self.last_request > self.alone_s):
            return f'no node on the domain but this one for {self.alone_s:g} s'
        return None

    def close(self) -> None:
        self.stop.set()
        for thread in self.threads:
            thread.join(timeout=10)
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()

    # -- the ops ---------------------------------------------------------------------------

    def answer(self, request) -> dict:
        if not isinstance(request, dict) or not isinstance(request.get('op'), str):
            raise Refused('a request is a JSON object with an "op"', 'bad')
        handler = getattr(self, f'op_{request["op"]}', None)
        if handler is None:
            raise Refused(f'unknown op {request["op"]!r}', 'bad')
        self.last_request = time.monotonic()
        self.requests += 1
        return handler(request)

    def op_ping(self, request) -> dict:
        return {'pid': os.getpid(), 'key': daemon.key(), 'since': self.since,
                'requests': self.requests, 'node': self.own}

    def op_shutdown(self, request) -> dict:
        self.stop.set()
        return {'pid': os.getpid()}

    def settled(self, settle: float, timeout: float, ready=lambda: True) -> bool:
        """Until the graph has not changed for settle s and ready() holds; False at timeout."""
        deadline = time.monotonic() + timeout
        while not (ready() and time.monotonic() - self.last_change >= settle):
            if time.monotonic() > deadline or self.stop.is_set():
                return False
            time.sleep(0.02)
        return True

    def op_nodes(self, request) -> dict:
        settle, timeout = _seconds(request, 'settle', 2.0), _seconds(request, 'timeout', 20.0)
        self.settled(settle, timeout, ready=lambda: bool(self.others()))
        return {'nodes': self.others()}

    def op_topics(self, request) -> dict:
        settle, timeout = _seconds(request, 'settle', 2.0), _seconds(request, 'timeout', 20.0)
        self.settled(settle, timeout, ready=lambda: bool(self.others()))
        topics = {}
        for name, types in self.node.get_topic_names_and_types():
            publishers = self.not_own(self.node.get_publishers_info_by_topic(name))
            subscribers = self.not_own(self.node.get_subscriptions_info_by_topic(name))
            if publishers or subscribers:    # not a topic of the daemon's alone (its /clock)
                topics[name] = [list(types), publishers, subscribers]
        return {'topics': topics, 'nodes': self.others()}

    def not_own(self, infos) -> int:
        """How many of a topic's endpoints are not the daemon's own (its status and /clock
        subscriptions, its /rosout publisher): the graph's counts, as the asker would see them
        with its own left out."""
        from mo2mo_ros.cli.introspect import full_name
        return sum(1 for i in infos if full_name(i.node_namespace, i.node_name) != self.own)

    def op_node_info(self, request) -> dict:
        from mo2mo_ros.cli.verbs.node import endpoints
        name = _text(request, 'name')
        settle, timeout = _seconds(request, 'settle', 2.0), _seconds(request, 'timeout', 20.0)
        present = self.settled(settle, timeout, ready=lambda: name in self.others())
        if not present and name not in self.others():
            return {'present': False, 'nodes': self.others()}
        try:
            found = endpoints(self.node, name, bool(request.get('include_hidden')))
        except Exception as error:  # noqa: BLE001 - rclpy's NodeNameNonExistentError
            raise Refused(f'node {name} left the graph while it was read ({error})', 'missing')
        return {'present': True, 'endpoints': {k: [[n, t] for n, t in v]
                                               for k, v in found.items()}}

    def status_subscription(self, topic_ns: str) -> list:
        from mo2mo_msgs.msg import LoopStatus

        from mo2mo_ros.client.watch import status_topic
        from mo2mo_ros.nodes.common import LATCHED_QOS
        topic = status_topic(topic_ns)
        with self.lock:
            if topic not in self.statuses:
                holder = [None]
                self.node.create_subscription(LoopStatus, topic,
                                              lambda msg: holder.__setitem__(0, msg), LATCHED_QOS)
                self.statuses[topic] = holder
            return self.statuses[topic]

    def _follow_clock(self, window: float) -> None:
        from rosgraph_msgs.msg import Clock

        from mo2mo_ros.cli.introspect import cdr_stamp_ns
        with self.lock:
            self.clock_leased_until = time.monotonic() + CLOCK_LEASE_S
            if self.clock is None:
                samples = self.clock_samples

                def on_clock(data: bytes) -> None:
                    now = time.monotonic()
                    samples.append((now, cdr_stamp_ns(data)))
                    while samples and samples[0][0] < now - CLOCK_KEEP_S:
                        samples.popleft()
                self.clock_since = time.monotonic()
                self.clock = self.node.create_subscription(Clock, '/clock', on_clock, 100,
                                                           raw=True)

    def op_status(self, request) -> dict:
        from mo2mo_ros.cli.ros import to_plain
        from mo2mo_ros.client.watch import status_topic
        namespace = request.get('ns', '/')
        if not isinstance(namespace, str):
            raise Refused('ns: give a namespace', 'bad')
        wait, window = _seconds(request, 'wait', 5.0), _seconds(request, 'window', 1.0, 600.0)
        ready, clock = bool(request.get('ready')), request.get('clock', True) is not False
        holder = self.status_subscription(namespace)
        topic = status_topic(namespace)
        deadline = time.monotonic() + wait

        def latest():
            """The status held, while a controller publishes it: once none does (the graph
            stopped), the last one held is not the graph's (it is kept, not cleared: a clear
            racing the next graph's first status would lose that latched one)."""
            return holder[0] if self.node.count_publishers(topic) else None
        while (latest() is None or (ready and not latest().ready)) and \
                time.monotonic() < deadline and not self.stop.is_set():
            time.sleep(0.02)
        status = latest()
        if status is None:
            return {'status': None}
        if not clock:
            return {'status': to_plain(status)}
        self._follow_clock(window)
        started = time.monotonic()
        looked = window
        if self.clock_since > started - window:   # followed for less than a window: what the
            first_by = started + window + 2.0     # direct path waits, the first /clock within
            while not self.clock_samples and time.monotonic() < first_by:   # window + 2 s,
                time.sleep(0.01)                                            # then the window
            if self.clock_samples:
                first = self.clock_samples[0][0]
                while time.monotonic() < first + window and not self.stop.is_set():
                    time.sleep(0.01)
            else:
                looked = first_by - started
        now = time.monotonic()
        samples = [[t, ns] for t, ns in list(self.clock_samples) if t >= now - window]
        return {'status': to_plain(status), 'clock': samples,
                'clock_wait': round(looked, 3), 'nodes': self.others()}

    def service_client(self, service: str, type_name: str):
        with self.lock:
            client = self.clients.get((service, type_name))
            if client is None:
                srv = service_class(type_name)
                client = self.node.create_client(srv, service)
                self.clients[(service, type_name)] = client
            return client

    def op_call(self, request) -> dict:
        from mo2mo_ros.cli.ros import from_plain, to_plain
        service, type_name = _text(request, 'service'), _text(request, 'type')
        wait, timeout = _seconds(request, 'wait', 20.0), _seconds(request, 'timeout', 60.0)
        client = self.service_client(service, type_name)
        try:
            message = from_plain(client.srv_type.Request, request.get('request') or {})
        except (ValueError, TypeError, AssertionError) as error:
            raise Refused(f'request of {service}: {error}', 'bad') from None
        deadline = time.monotonic() + wait
        while not client.service_is_ready():
            if time.monotonic() > deadline or self.stop.is_set():
                raise Refused(f'no service {service} after {wait:.0f} s', 'no_service')
            time.sleep(0.02)
        future = client.call_async(message)
        answer_by = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > answer_by or self.stop.is_set():
                client.remove_pending_request(future)
                raise Refused(f'no answer to {service} after {timeout:.0f} s', 'timeout')
            time.sleep(0.005)
        return {'response': to_plain(future.result())}


#: package/srv/Name, each token a ROS name's characters
SERVICE_TYPE = re.compile(r'^([a-z][a-z0-9_]*)/srv/([A-Z][A-Za-z0-9]*)$')


def service_class(type_name: str):
    """The service class of 'package/srv/Name', imported only where the ament index lists it
    as an interface of an installed package: a request names data, never a module to run (an
    import by name runs the module's top level)."""
    from ament_index_python.packages import get_resource

    from mo2mo_ros.cli.ros import message_class
    match = SERVICE_TYPE.match(type_name) if isinstance(type_name, str) else None
    if match is None:
        raise Refused(f'type {type_name!r}: give package/srv/Name', 'bad')
    package, name = match.groups()
    try:
        listed = get_resource('rosidl_interfaces', package)[0].split()
    except LookupError:
        raise Refused(f'type {type_name}: {package} is no installed interface package',
                      'bad') from None
    if f'srv/{name}.idl' not in listed:
        raise Refused(f'type {type_name}: {package} has no service {name}', 'bad')
    try:
        return message_class(type_name)
    except Exception as error:  # noqa: BLE001 - CliError: not importable here
        raise Refused(str(error), 'bad') from None


class Handler(socketserver.StreamRequestHandler):
    timeout = 30.0        # [s] a connection that sends no line is dropped, not waited on

    def handle(self) -> None:
        try:
            line = self.rfile.readline(daemon.MAX_LINE + 1)
            if len(line) > daemon.MAX_LINE:
                reply = {'ok': False, 'error': 'request too long', 'kind': 'bad'}
            else:
                try:
                    reply = {'ok': True, **self.server.graph.answer(json.loads(line))}
                except ValueError:
                    reply = {'ok': False, 'error': 'a request is one line of JSON', 'kind': 'bad'}
                except Refused as refused:
                    reply = {'ok': False, 'error': str(refused), 'kind': refused.kind}
                except Exception as error:  # noqa: BLE001 - said to the caller, the daemon goes on
                    reply = {'ok': False, 'error': f'{type(error).__name__}: {error}'}
            self.wfile.write(json.dumps(reply).encode() + b'\n')
        except OSError:
            pass          # the caller went away


class Server(socketserver.ThreadingMixIn, socketserver.UnixStreamServer):
    daemon_threads = True


def say(message: str) -> None:
    print(f'[mo2mo daemon {time.strftime("%H:%M:%S")} pid {os.getpid()}] {message}', flush=True)


def main() -> int:
    lock = daemon.take_lock()
    if lock is None:
        say(f'a daemon for {daemon.key()} runs already (pid {daemon.holder_pid()})')
        return 0
    try:
        alone_s()
    except ValueError as error:
        say(f'not started: {error}')
        os.close(lock)
        return 2
    path = daemon.socket_path()
    try:
        path.unlink()                       # a stale one: its daemon is gone (we hold the lock)
        say(f'removed the stale socket {path}')
    except FileNotFoundError:
        pass
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(signum, lambda number, frame: stop.set())
    graph = server = None
    try:
        graph = GraphDaemon()               # first: the socket appears once it can answer
        old_umask = os.umask(0o177)         # the socket: this user's only
        try:
            server = Server(str(path), Handler)
        finally:
            os.umask(old_umask)
        server.graph = graph
        serving = threading.Thread(target=server.serve_forever, kwargs={'poll_interval': 0.1},
                                   daemon=True)
        serving.start()
        say(f'serving {daemon.key()} (ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}) '
            f'at {path}')
        why = 'asked to stop (SIGTERM / SIGINT)'
        while not stop.wait(0.2):
            if graph.stop.is_set():
                why = 'asked to stop (shutdown)'
                break
            reason = graph.should_exit()
            if reason:
                why = reason
                break
        say(f'exiting: {why}')
        server.shutdown()
    finally:
        if server is not None:
            server.server_close()
            try:
                path.unlink()
            except FileNotFoundError:
                pass
        if graph is not None:
            graph.close()
        os.close(lock)
    say('stopped')
    return 0


if __name__ == '__main__':
    sys.exit(main())
