"""mo2mo up: the whole graph (client/graph.py GRAPH), one process per node or composed, until
Ctrl-C, which stops every node process (SIGINT, as Ctrl-C stops a node) and waits for it."""
from __future__ import annotations

import os
from pathlib import Path
import signal
import time

from mo2mo_ros.cli.registry import CliError, Verb
from mo2mo_ros.client.graph import CONFIG_DIR, NODE_NAMES, select_nodes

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
                        help="the translator's checkpoint (default: each translate names one)")
    parser.add_argument('--ready-timeout', type=float, default=180.0, metavar='S',
                        help='say so when the graph is not ready after this long (it keeps '
                             'running; default: %(default)s s)')


def say(message: str) -> None:
    print(f'[mo2mo up {time.strftime("%H:%M:%S")}] {message}', flush=True)


def run(args) -> int:
    from mo2mo_ros.client.graph import Graph
    if not (args.config_dir / 'bilateral_controller.yaml').is_file():
        raise CliError(f'no parameters files in {args.config_dir} (--config-dir)')
    if args.model is not None and not args.model.is_file():
        raise CliError(f'no checkpoint {args.model} (--model)')
    nodes = select_nodes(args.nodes, live_view=args.live_view)
    overrides = {'translator': {'model': str(args.model.resolve())}} if args.model else {}
    # Ctrl-C (SIGINT) and SIGTERM both end the wait below; the nodes are stopped by Graph
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, frame: stop.append(number))
    say(f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}, namespace {"/" + args.ns.strip("/")}'
        f', nodes: {", ".join(s.name for s in nodes)}')
    code = 0
    graph = Graph(args.output_dir.resolve(), args.config_dir, separate=not args.composed,
                  nodes=nodes, namespace=args.ns, overrides=overrides, say=say)
    with graph:
        for process in graph.processes:
            say(f'started {process.name} (pid {process.process.pid}), log {process.log_path}')
        watch = _Watch(args) if any(s.name == 'controller' for s in nodes) else None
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
    """The controller's latched ~/status, followed from a node of up's own."""

    def __init__(self, args):
        import threading

        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from mo2mo_ros.client.watch import GraphWatch
        self.context = rclpy.Context()
        rclpy.init(args=['mo2mo', *args.ros_args], context=self.context,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'mo2mo_up_{os.getpid()}', context=self.context)
        self.watch = GraphWatch(self.node, args.ns)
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
