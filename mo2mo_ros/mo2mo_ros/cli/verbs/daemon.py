"""mo2mo daemon start|stop|status: the graph daemon (cli/daemon_server.py), as `ros2 daemon`:
one process per ROS_DOMAIN_ID (and discovery range) holding a node that has discovered the graph,
which the graph verbs ask over a Unix socket (cli/daemon.py) instead of discovering it
themselves. `mo2mo daemon start` starts it, and so does the first graph verb that finds none (as
ros2cli's: that call discovers the graph itself, the next ones ask the daemon); --no-daemon (or
$MO2MO_NO_DAEMON=1) neither asks nor starts one. It exits on `stop`, SIGTERM, after 2 h without a
request, or once its domain has shown no node but its own for a minute with no request
meanwhile (a graph stopped leaves no daemon for long)."""
from __future__ import annotations

import time

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('action', choices=('start', 'stop', 'status'),
                        help='start: one for this ROS_DOMAIN_ID (if none runs); stop it; status: '
                             'whether one runs')


def describe(answer: dict) -> str:
    from mo2mo_ros.cli import daemon
    up = time.time() - answer['since']
    return (f'the daemon runs (pid {answer["pid"]}, node {answer["node"]}, up {up:.0f} s, '
            f'{answer["requests"]} requests) at {daemon.socket_path()}')


def run(args) -> int:
    import os

    from mo2mo_ros.cli import daemon
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    if args.action == 'start':
        answer = daemon.ping()
        if answer is not None:
            print(f'{describe(answer)}: already running')
            return 0
        print(f'{describe(daemon.start())}: started')
        return 0
    if args.action == 'stop':
        pid = daemon.stop()
        if pid is None:
            print(f'no daemon running on ROS_DOMAIN_ID={domain}')
            return 0
        print(f'the daemon (pid {pid}) stopped')
        return 0
    answer = daemon.ping()
    if answer is not None:
        print(describe(answer))
        return 0
    pid = daemon.holder_pid()
    if pid is not None:
        raise CliError(f'the daemon pid {pid} holds {daemon.lock_path()} but does not answer at '
                       f'{daemon.socket_path()} (starting, or stuck: mo2mo daemon stop)')
    stale = ' (its stale socket removed)' if daemon.remove_stale() else ''
    print(f'no daemon running on ROS_DOMAIN_ID={domain}{stale}')
    return 0


VERB = Verb('daemon', 'the graph daemon that answers the graph verbs at once: start, stop, status',
            'mo2mo daemon status', run, add_arguments, rank=20, offline=True)
