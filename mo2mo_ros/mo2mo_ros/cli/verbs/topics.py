"""mo2mo topics: the graph's topics once discovery has settled (nothing new for --settle s: no
topic, type, node or publisher appeared). A process discovers the graph anew each time (no daemon
as ros2cli's): on a loaded machine, a longer --settle lists more completely. Hidden topics (a
token of the name starts with '_': the actions' /<action>/_action/* topics) are left out unless
--include-hidden-topics, as `ros2 topic list` does."""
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
    from mo2mo_ros.cli.ros import hint
    start = last_change = time.monotonic()
    seen = None
    while True:
        now = time.monotonic()
        names = dict(node.get_topic_names_and_types())
        others = sorted(n for n, _ in node.get_node_names_and_namespaces() if n != node.get_name())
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


def run(args) -> int:
    from mo2mo_ros.cli.introspect import is_hidden
    from mo2mo_ros.cli.ros import session
    with session(args, 'topics') as client:
        topics = discovered(args, client)
        shown = sorted(n for n in topics if args.include_hidden_topics or not is_hidden(n))
        if args.count_topics:
            print(len(shown))
            return 0
        rows = []
        for name in shown:
            row = name
            if args.types or args.verbose:
                row += f' [{", ".join(topics[name])}]'
            if args.verbose:
                row += (f'  {client.count_publishers(name)} pub, '
                        f'{client.count_subscribers(name)} sub')
            rows.append(row)
    print('\n'.join(rows))
    return 0


VERB = Verb('topics', 'list the topics of the graph (-t: types, -v: counts; hidden ones with '
            '--include-hidden-topics)', 'mo2mo topics -t',
            run, add_arguments, rank=10)
