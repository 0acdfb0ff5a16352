"""mo2mo topics: the graph's topics once discovery has settled (nothing new for --settle s: no
topic, type, node or publisher appeared). Through the graph daemon where one runs (`mo2mo daemon
start`, as ros2cli's): its graph has settled long before, the answer is at once; otherwise (or
--no-daemon) this process discovers the graph anew: on a loaded machine, a longer --settle lists
more completely. The counts (-v) leave out the asker's own endpoints (this command's node, or the
daemon's). Hidden topics (a token of the name starts with '_': the actions' /<action>/_action/*
topics) are left out unless --include-hidden-topics, as `ros2 topic list` does."""
from __future__ import annotations

import time

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('-t', '--types', action='store_true', help='with their types')
    parser.add_argument('-v', '--verbose', action='store_true',
                        help='with types and publisher / subscriber counts')
    parser.add_argument('-c', '--count-topics', action='store_true',
                        help='only the number of topics')
    parser.add_argument('--include-hidden-topics', action='store_true',
                        help="also the hidden topics (a name token starting with '_', as the "
                             "actions' /<action>/_action/feedback and status)")
    parser.add_argument('--settle', type=float, default=2.0, metavar='S',
                        help='discovery is done when no topic appeared for this long '
                             '(within --timeout; default: %(default)s s)')


def discovered(args, node, what='topics'):
    """{name: types} once no new name appeared for --settle s; CliError if the graph shows no
    node but ours within --timeout."""
    from mo2mo_ros.cli.daemon import NAME_PREFIX
    from mo2mo_ros.cli.ros import hint
    start = last_change = time.monotonic()
    seen = None
    while True:
        now = time.monotonic()
        names = dict(node.get_topic_names_and_types())
        others = sorted(n for n, _ in node.get_node_names_and_namespaces()
                        if n != node.get_name() and not n.startswith(NAME_PREFIX))
        signature = (sorted((k, tuple(v)) for k, v in names.items()), others,
                     [node.count_publishers(k) for k in sorted(names)])
        if signature != seen:
            seen, last_change = signature, now
        if others and now - last_change >= args.settle:
            return names
        if now - start > args.timeout:
            if not others:
                raise CliError(f'no node in the graph after {args.timeout:.0f} s: {hint(args)}')
            return names
        time.sleep(0.05)


def from_daemon(args) -> dict:
    """{name: (types, publishers, subscribers)} from the daemon, once settled as discovered()."""
    from mo2mo_ros.cli import daemon
    from mo2mo_ros.cli.ros import hint
    reply = daemon.request('topics', args.timeout + daemon.ANSWER_MARGIN_S, settle=args.settle,
                           timeout=args.timeout)
    if not reply['nodes']:
        raise CliError(f'no node in the graph after {args.timeout:.0f} s: {hint(args)}')
    return {name: (types, publishers, subscribers)
            for name, (types, publishers, subscribers) in reply['topics'].items()}


def direct(args) -> dict:
    from mo2mo_ros.cli.daemon import NAME_PREFIX
    from mo2mo_ros.cli.ros import session
    with session(args, 'topics') as client:
        topics = discovered(args, client)
        own = (client.get_namespace(), client.get_name())

        def others(infos) -> int:      # this command's own endpoints and a daemon's left out
            return sum(1 for i in infos if (i.node_namespace, i.node_name) != own
                       and not i.node_name.startswith(NAME_PREFIX))
        counted = {name: (types, others(client.get_publishers_info_by_topic(name)),
                          others(client.get_subscriptions_info_by_topic(name)))
                   for name, types in topics.items()}
        return {name: row for name, row in counted.items() if row[1] or row[2]}


def run(args) -> int:
    from mo2mo_ros.cli.introspect import is_hidden
    from mo2mo_ros.cli.ros import either
    topics = either(args, lambda via_daemon: from_daemon(args) if via_daemon else direct(args))
    shown = sorted(n for n in topics if args.include_hidden_topics or not is_hidden(n))
    if args.count_topics:
        print(len(shown))
        return 0
    rows = []
    for name in shown:
        types, publishers, subscribers = topics[name]
        row = name
        if args.types or args.verbose:
            row += f' [{", ".join(types)}]'
        if args.verbose:
            row += f'  {publishers} pub, {subscribers} sub'
        rows.append(row)
    print('\n'.join(rows))
    return 0


VERB = Verb('topics', 'list the topics of the graph (-t: types, -v: counts; hidden ones with '
            '--include-hidden-topics)', 'mo2mo topics -t',
            run, add_arguments, rank=10)
