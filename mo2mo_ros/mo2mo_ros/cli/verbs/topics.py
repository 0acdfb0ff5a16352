"""mo2mo topics: the graph's topics once discovery has settled (nothing new for --settle s: no
topic, type, node or publisher appeared). A process discovers the graph anew each time (no daemon
as ros2cli's): on a loaded machine, a longer --settle lists more completely."""
from __future__ import annotations

import time

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('-t', '--types', action='store_true', help='with their types')
    parser.add_argument('-v', '--verbose', action='store_true',
                        help='with types and publisher / subscriber counts')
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
    from mo2mo_ros.cli.ros import session
    with session(args, 'topics') as client:
        topics = discovered(args, client)
        rows = []
        for name in sorted(topics):
            row = name
            if args.types or args.verbose:
                row += f' [{", ".join(topics[name])}]'
            if args.verbose:
                row += (f'  {client.count_publishers(name)} pub, '
                        f'{client.count_subscribers(name)} sub')
            rows.append(row)
    print('\n'.join(rows))
    return 0


VERB = Verb('topics', 'list the topics of the graph (-t: types, -v: counts)', 'mo2mo topics -t',
            run, add_arguments, rank=10)
