"""mo2mo up: the whole graph (client/graph.py GRAPH), one process per node or composed, until
Ctrl-C, which stops every node process (SIGINT, as Ctrl-C stops a node) and waits for it.

SIGTERM and SIGHUP (the terminal closed) stop it as Ctrl-C does; SIGKILL cannot be caught, so its
node processes watch it (tools/processes.py: a pipe whose end only up holds) and stop themselves.
One graph per domain and namespace: before starting, up refuses (exit 1) where a node of its graph
already runs on ROS_DOMAIN_ID in --ns (claimed on this host, or seen on the graph), naming it."""
from __future__ import annotations

import os
from pathlib import Path
import signal
import time

from mo2mo_ros.cli.registry import CliError, Verb
from mo2mo_ros.client.graph import CONFIG_DIR, NODE_NAMES, Graph, select_nodes
from mo2mo_ros.tools import claims

#: the name `mo2mo up` claims in its namespace for its life (tools/claims.py)
UP_CLAIM = '_mo2mo_up'
#: How often up looks whether its node processes still run [s]
CHECK_S = 0.2


def add_arguments(parser) -> None:
    parser.add_argument('--config-dir', type=Path, default=CONFIG_DIR,
                        help='parameters files, one per node (default: %(default)s)')
    parser.add_argument('--output-dir', type=Path, default=Path('output/graph'),
                        help='bags/, translations/ and logs/ go here (default: %(default)s)')
    parser.add_argument('--nodes', nargs='+', metavar='NODE', choices=NODE_NAMES,
                        help=f'start only these ({", ".join(NODE_NAMES)}; default: all but '
                             'live_view)')
    parser.add_argument('--composed', action='store_true',
                        help='the robot loop (sims, controller, operator) in one '
                             'robot_loop process (one thread owns the period)')
    parser.add_argument('--live-view', action='store_true',
                        help='also live_view (Foxglove: ws://127.0.0.1:8765)')
    parser.add_argument('--model', type=Path,
                        help="the translator's model: a GAN checkpoint or an expert hand's JSON "
                             '(default: each translate names one)')
    parser.add_argument('--ready-timeout', type=float, default=180.0, metavar='S',
                        help='say so when the graph is not ready after this long (it keeps '
                             'running; default: %(default)s s)')


def say(message: str) -> None:
    try:
        print(f'[mo2mo up {time.strftime("%H:%M:%S")}] {message}', flush=True)
    except (OSError, ValueError):   # the terminal is gone (SIGHUP): stop the graph all the same
        pass


def graph_names(nodes, namespace: str) -> list[str]:
    """The fully qualified names the graph's nodes take (and /clock, which its follower
    publishes)."""
    names = [spec.remapped_namespace(namespace).rstrip('/') + '/' + spec.executable
             for spec in nodes]
    if any(spec.name == 'follower' for spec in nodes):
        names.append(claims.CLOCK)
    return names


def refuse_if_taken(names, probe) -> None:
    """CliError naming the first of names another graph runs on this domain: its claim on this
    host at once, else what probe's node sees on the graph within claims.graph_look_s()."""
    if not claims.claims_apply():
        return
    domain = claims.domain_id()
    held = claims.holders(domain, names)
    if held:
        name, pid = next(iter(held.items()))
        raise CliError(claims.refusal(name, domain, claims.describe_pid(pid)))
    if probe is None:
        return
    nodes = set(names) - {claims.CLOCK}

    def seen():
        found = {namespace.rstrip('/') + '/' + name
                 for name, namespace in probe.node.get_node_names_and_namespaces()} & nodes
        if claims.CLOCK in names and probe.node.count_publishers(claims.CLOCK):
            found.add(claims.CLOCK)
        return found
    found = claims.confirmed(seen, probe.started_at + claims.graph_look_s(),
                             claims.GRAPH_CONFIRM_S)
    if found:
        raise CliError(claims.refusal(sorted(found)[0], domain, 'seen on the graph'))
    # up looked: its nodes only claim their names (no second look of their own)
    os.environ[claims.GRAPH_LOOK_ENV] = '0'


def run(args) -> int:
    if not (args.config_dir / 'bilateral_controller.yaml').is_file():
        raise CliError(f'no parameters files in {args.config_dir} (--config-dir)')
    if args.model is not None and not args.model.is_file():
        raise CliError(f'no translator file {args.model} (--model)')
    nodes = select_nodes(args.nodes, live_view=args.live_view)
    overrides = {'translator': {'model': str(args.model.resolve())}} if args.model else {}
    # Ctrl-C (SIGINT), SIGTERM and SIGHUP (the terminal closed) end the wait below; the nodes
    # are stopped by Graph, in order
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, lambda number, frame: stop.append(number))
    namespace = '/' + args.ns.strip('/')
    watch = _Watch(args, status=any(s.name == 'controller' for s in nodes))
    try:
        refuse_if_taken(graph_names(nodes, namespace), watch)
    except BaseException:
        watch.close()
        raise
    # the namespace is taken from now on, before its nodes have started (a `mo2mo write` right
    # after `mo2mo up` waits for them instead of finding no graph on this host: cli/ros.py)
    starting = claims.Claims()
    starting.take(claims.domain_id(), [namespace.rstrip('/') + '/' + UP_CLAIM])
    if stop:
        watch.close()
        return 130
    say(f'ROS_DOMAIN_ID={claims.domain_id()}, namespace {namespace}'
        f', nodes: {", ".join(s.name for s in nodes)}')
    code = 0
    graph = Graph(args.output_dir.resolve(), args.config_dir, separate=not args.composed,
                  nodes=nodes, namespace=args.ns, overrides=overrides, say=say)
    if watch.watch is None:
        watch.close()
        watch = None
    with graph:
        for process in graph.processes:
            say(f'started {process.name} (pid {process.process.pid}), log {process.log_path}')
        started, warned = time.monotonic(), False
        try:
            while not stop:
                dead = [p for p in graph.processes if not p.alive()]
                if dead:
                    p = dead[0]
                    say(f'{p.name} exited ({p.process.returncode}); its log {p.log_path} ends:\n'
                        + p.log_tail(15))
                    code = 1
                    break
                if watch is not None:
                    if watch.ready_message() is not None:
                        say(f'graph ready: {watch.ready_message()}. Ctrl-C stops it.')
                        watch.close()
                        watch = None
                    elif not warned and time.monotonic() - started > args.ready_timeout:
                        say(f'not ready after {args.ready_timeout:.0f} s: {watch.waiting()} '
                            '(still waiting; `mo2mo status` shows it)')
                        warned = True
                time.sleep(CHECK_S)
        finally:
            if watch is not None:
                watch.close()
            say('stopping ' + ', '.join(p.name for p in reversed(graph.processes)))
    codes = [p.process.returncode for p in graph.processes]
    return code or (0 if all(c == 0 for c in codes) else 1)


class _Watch:
    """A node of up's own: the graph it looks at before starting (refuse_if_taken), then (status)
    the controller's latched ~/status, which it follows."""

    def __init__(self, args, status: bool = True):
        import threading

        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from mo2mo_ros.client.watch import GraphWatch
        self.started_at = time.monotonic()
        self.context = rclpy.Context()
        rclpy.init(args=['mo2mo', *args.ros_args], context=self.context,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'mo2mo_up_{os.getpid()}', context=self.context)
        self.watch = GraphWatch(self.node, args.ns) if status else None
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:   # noqa: BLE001 - shut down under it
            pass

    def ready_message(self) -> str | None:
        status = self.watch.status
        return status.message if status is not None and status.ready else None

    def waiting(self) -> str:
        status = self.watch.status
        return (f'no {self.watch.status_topic} yet' if status is None
                else status.message or status.waiting_for)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=5.0)
        self.node.destroy_node()
        self.context.try_shutdown()


VERB = Verb('up', 'bring up the whole graph (one process per node; --composed), until Ctrl-C',
            'mo2mo up --output-dir output/graph --model output/demo/gan/checkpoint_last.safetensors',
            run, add_arguments, rank=0)
