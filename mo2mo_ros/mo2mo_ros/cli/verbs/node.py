"""mo2mo node list | info NAME: the graph's nodes, and one node's publishers, subscribers,
services and actions, as `ros2 node list` / `ros2 node info` print them. Hidden nodes (a name
starting with '_', as live_view's _live_view_taps) are left out of the list unless --all, hidden
topics and services (an action's /<action>/_action/*) out of info unless --include-hidden: the
action is listed under Action Servers / Clients. This command's own node is never listed.
Discovery is done when nothing changed for --settle s (within --timeout), as in `mo2mo topics`;
through the graph daemon where one runs (mo2mo daemon), whose graph has settled already."""
from __future__ import annotations

import time

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('action', choices=('list', 'info'),
                        help='list: the nodes; info: what NAME publishes, subscribes, serves')
    parser.add_argument('name', nargs='?', metavar='NAME',
                        help='info: the node, e.g. /bilateral_controller (or relative to --ns)')
    parser.add_argument('-a', '--all', action='store_true',
                        help="list: also the hidden nodes (a name starting with '_')")
    parser.add_argument('-c', '--count-nodes', action='store_true',
                        help='list: only the number of nodes')
    parser.add_argument('--include-hidden', action='store_true',
                        help="info: also the hidden topics and services (an action's _action/*)")
    parser.add_argument('--settle', type=float, default=2.0, metavar='S',
                        help='discovery is done when nothing changed for this long '
                             '(within --timeout; default: %(default)s s)')


def settled(args, client, look, ready=lambda seen: True):
    """look() once it returned the same for --settle s and ready(it) holds; at --timeout what it
    returns then (CliError from ready's caller when that is not enough)."""
    start = last_change = time.monotonic()
    seen = None
    while True:
        now = time.monotonic()
        current = look()
        if current != seen:
            seen, last_change = current, now
        if ready(seen) and now - last_change >= args.settle:
            return seen
        if now - start > args.timeout:
            return seen
        time.sleep(0.05)


def other_nodes(client) -> list[str]:
    from mo2mo_ros.cli.introspect import full_name
    own = full_name(client.get_namespace(), client.get_name())
    return sorted(n for n in (full_name(ns, name) for name, ns in
                              client.get_node_names_and_namespaces()) if n != own)


def hidden_daemons(nodes: list[str]) -> list[str]:
    """nodes without the graph daemon's own (cli/daemon.py), as a node's own is left out."""
    from mo2mo_ros.cli.daemon import NAME_PREFIX
    return [n for n in nodes if not n.rsplit('/', 1)[-1].startswith(NAME_PREFIX)]


def run_list(args, client) -> int:
    from mo2mo_ros.cli import daemon
    from mo2mo_ros.cli.introspect import is_hidden
    from mo2mo_ros.cli.ros import hint
    if client is None:
        nodes = daemon.request('nodes', args.timeout + daemon.ANSWER_MARGIN_S,
                               settle=args.settle, timeout=args.timeout)['nodes']
    else:
        nodes = settled(args, client, lambda: other_nodes(client), ready=bool)
    nodes = hidden_daemons(nodes)
    if not nodes:
        raise CliError(f'no node in the graph after {args.timeout:.0f} s: {hint(args)}')
    shown = [n for n in nodes if args.all or not is_hidden(n)]
    print(len(shown) if args.count_nodes else '\n'.join(shown))
    return 0


def endpoints(client, name: str, include_hidden: bool) -> dict[str, list[tuple[str, list]]]:
    """{section: [(topic / service / action, types)]} of the node, as ros2 node info groups them."""
    from rclpy.action import (get_action_client_names_and_types_by_node,
                              get_action_server_names_and_types_by_node)

    from mo2mo_ros.cli.introspect import is_hidden, split_name
    namespace, base = split_name(name)
    found = {
        'Subscribers': client.get_subscriber_names_and_types_by_node(base, namespace),
        'Publishers': client.get_publisher_names_and_types_by_node(base, namespace),
        'Service Servers': client.get_service_names_and_types_by_node(base, namespace),
        'Service Clients': client.get_client_names_and_types_by_node(base, namespace),
        'Action Servers': get_action_server_names_and_types_by_node(client, base, namespace),
        'Action Clients': get_action_client_names_and_types_by_node(client, base, namespace),
    }
    return {section: sorted((n, sorted(types)) for n, types in entries
                            if include_hidden or not is_hidden(n))
            for section, entries in found.items()}


def run_info(args, client) -> int:
    from mo2mo_ros.cli import daemon
    from mo2mo_ros.cli.ros import hint, resolve
    if not args.name:
        raise CliError('node info needs NAME, e.g. mo2mo node info /bilateral_controller '
                       '(mo2mo node list names them)')
    name = resolve(args, args.name)
    if client is None:
        try:
            reply = daemon.request('node_info', args.timeout + daemon.ANSWER_MARGIN_S, name=name,
                                   include_hidden=args.include_hidden, settle=args.settle,
                                   timeout=args.timeout)
        except daemon.DaemonRefused as refused:
            raise CliError(str(refused)) from None
        present, nodes = reply['present'], hidden_daemons(reply.get('nodes', []))
        found = reply.get('endpoints', {})
    else:
        present = settled(args, client, lambda: name in other_nodes(client), ready=bool)
        nodes = hidden_daemons(other_nodes(client)) if not present else []
    if not present:
        raise CliError(f'no node {name} in the graph after {args.timeout:.0f} s '
                       + (f'(it has: {" ".join(nodes)})' if nodes else f': {hint(args)}'))
    if client is not None:
        try:
            found = settled(args, client, lambda: endpoints(client, name, args.include_hidden))
        except Exception as error:  # noqa: BLE001 - rclpy's NodeNameNonExistentError: it went away
            raise CliError(f'node {name} left the graph while it was read ({error})') from None
    lines = [name]
    for section, entries in found.items():
        lines.append(f'  {section}:')
        lines += [f'    {n}: {", ".join(types)}' for n, types in entries]
    print('\n'.join(lines))
    return 0


def run(args) -> int:
    from mo2mo_ros.cli.ros import either, session
    if args.action == 'list' and args.name:
        raise CliError(f'node list takes no NAME ({args.name!r}): mo2mo node info {args.name}')
    verb = run_list if args.action == 'list' else run_info

    def body(via_daemon: bool) -> int:
        if via_daemon:
            return verb(args, None)
        with session(args, 'node') as client:
            return verb(args, client)
    return either(args, body)


VERB = Verb('node', 'the nodes of the graph (list; -a: hidden ones too), a node\'s topics, '
            'services and actions (info NAME)', 'mo2mo node info /bilateral_controller',
            run, add_arguments, rank=13)
