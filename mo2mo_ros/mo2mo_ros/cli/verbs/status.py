"""mo2mo status: the controller's latched ~/status (mo2mo_msgs/LoopStatus), the nodes of the
graph and the loop's rate (periods of /clock per wall second, and sim time per wall time).
Through the graph daemon where one runs (mo2mo daemon): it follows /clock for a while after a
status, so the next one answers from the last --window s it holds."""
from __future__ import annotations

import time

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('--wait', action='store_true',
                        help='wait until the graph is ready (within --timeout); exit 1 if not')
    parser.add_argument('--window', type=float, default=1.0, metavar='S',
                        help='wall time over which the loop rate is measured (default: %(default)s s)')


def not_ready(args, status: dict) -> CliError:
    return CliError(f'graph not ready after {args.timeout:.0f} s: {status["message"]} '
                    '(--timeout to wait longer)')


def from_daemon(args):
    """(status as a dict, /clock samples [(wall s, ns)], the nodes, how long /clock was looked
    for [s]) from the daemon."""
    from mo2mo_ros.cli.ros import daemon_status
    reply = daemon_status(args, patient=args.wait, window=args.window)
    if args.wait and not reply['status']['ready']:
        raise not_ready(args, reply['status'])
    return reply['status'], reply['clock'], reply['nodes'], reply['clock_wait']


def direct(args):
    """from_daemon's, from a node of this process."""
    from rosgraph_msgs.msg import Clock

    from mo2mo_ros.cli.ros import session, to_plain, wait_status
    from mo2mo_ros.nodes.common import time_to_ns
    with session(args, 'status') as client:
        status = wait_status(args, client, patient=args.wait)
        if args.wait:
            deadline = time.monotonic() + args.timeout
            while not client.watch.ready:
                if time.monotonic() > deadline:
                    raise not_ready(args, to_plain(client.watch.status))
                time.sleep(0.05)
            status = client.watch.status
        stamps, started = [], time.monotonic()
        client.create_subscription(Clock, '/clock', lambda m: stamps.append(
            (time.monotonic(), time_to_ns(m.clock))), 100)
        # the window starts at the first /clock, not at the subscription: matching it to the
        # sims' publishers takes what discovery takes (seconds on a busy machine)
        first_by = time.monotonic() + (args.timeout if args.wait else args.window + 2.0)
        while not stamps and time.monotonic() < first_by:
            time.sleep(0.01)
        if stamps:
            time.sleep(args.window)
        samples = list(stamps)
        nodes = sorted((ns.rstrip('/') + '/' + name) for name, ns in
                       client.get_node_names_and_namespaces()
                       if not name.startswith('mo2mo_status_'))
    return to_plain(status), samples, nodes, first_by - started


def run(args) -> int:
    from mo2mo_ros.cli.daemon import NAME_PREFIX
    from mo2mo_ros.cli.ros import either
    status, samples, nodes, looked = either(
        args, lambda via_daemon: (from_daemon if via_daemon else direct)(args))
    nodes = [n for n in nodes if not n.rsplit('/', 1)[-1].startswith(NAME_PREFIX)]
    stamp = status['stamp']['sec'] + status['stamp']['nanosec'] * 1e-9
    print(f'graph: {"ready" if status["ready"] else "not ready"}, mode {status["mode"] or "?"}')
    print(f'  status:      {status["message"]}')
    print(f'  waiting for: {status["waiting_for"] or "-"}')
    print(f'  changed at:  {stamp:.3f} s sim time (the status is latched: sent when it changes)')
    if len(samples) >= 2:
        wall = samples[-1][0] - samples[0][0]
        sim = (samples[-1][1] - samples[0][1]) * 1e-9
        print(f'  loop:        {(len(samples) - 1) / wall:.0f} periods/s, '
              f'{sim / wall:.2f}x real time (/clock over {wall:.1f} s)')
    else:
        print(f'  loop:        no /clock in {looked:.1f} s (paused, or no sim publishes it)')
    print(f'nodes ({len(nodes)}): ' + ' '.join(nodes))
    return 0


VERB = Verb('status', 'the loop status (ready, mode, what it waits for), nodes and loop rate',
            'mo2mo status --wait', run, add_arguments, rank=1)
