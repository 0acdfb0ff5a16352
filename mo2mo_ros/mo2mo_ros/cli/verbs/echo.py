"""mo2mo echo: print a topic's messages as YAML (its type and QoS from its publishers); --field
a.b prints one field of each (ros2 topic echo's --field: dots select sub-fields; here an integer
token also indexes a sequence, position.0). A path the type does not have is refused before any
message is waited for, naming the fields it has."""
from __future__ import annotations

import time

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('topic', metavar='TOPIC', help='absolute, or relative to --ns')
    parser.add_argument('--once', action='store_true', help='print one message and exit')
    parser.add_argument('--count', type=int, metavar='N', help='print N messages and exit')
    parser.add_argument('--no-arr', action='store_true', help="don't print array fields' values")
    parser.add_argument('--field', metavar='FIELD',
                        help="print this field of each message, sub-fields joined by '.' (e.g. "
                             'header.stamp, position, position.0)')
    parser.add_argument('--message-timeout', type=float, metavar='S',
                        help='with --once / --count: exit 1 if they did not come within S s')


def run(args) -> int:
    from mo2mo_ros.cli.introspect import check_field, field_path, select_field
    from mo2mo_ros.cli.ros import message_class, resolve, session, subscriber_qos, to_plain, \
        to_yaml, topic_type
    topic = resolve(args, args.topic)
    wanted = 1 if args.once else args.count
    tokens = field_path(args.field) if args.field is not None else None
    with session(args, 'echo') as client:
        type_name = topic_type(args, client, topic)
        msg_type = message_class(type_name)
        if tokens:
            check_field(msg_type, tokens, type_name)
        received = []
        subscription = client.create_subscription(msg_type, topic, received.append,
                                                  subscriber_qos(client, topic))
        shown, start = 0, time.monotonic()
        while wanted is None or shown < wanted:
            if shown < len(received):
                msg = received[shown]
                if tokens:
                    msg = select_field(msg, tokens, type_name)
                plain = to_plain(msg)
                if args.no_arr and isinstance(plain, dict):
                    print(to_yaml_plain({k: ('<array>' if isinstance(v, list) else v)
                                         for k, v in plain.items()}))
                elif args.no_arr and isinstance(plain, list):
                    print('<array>')
                elif tokens:
                    print(scalar_yaml(plain))
                else:
                    print(to_yaml(msg))
                print('---', flush=True)
                shown += 1
                continue
            if args.message_timeout and time.monotonic() - start > args.message_timeout:
                raise CliError(f'{shown} of {wanted} messages on {topic} in '
                               f'{args.message_timeout:.0f} s')
            time.sleep(0.01)
        client.destroy_subscription(subscription)   # no take of it left when the client ends
    return 0


def scalar_yaml(value) -> str:
    """A field's value as YAML, a number or a string without the document end (...) YAML writes
    after a lone scalar."""
    import yaml
    text = yaml.safe_dump(value, sort_keys=False, allow_unicode=True, default_flow_style=None,
                          width=100).rstrip()
    return text[:-4].rstrip() if text.endswith('\n...') else text


def to_yaml_plain(value) -> str:
    import yaml
    return yaml.safe_dump(value, sort_keys=False, allow_unicode=True).rstrip()


VERB = Verb('echo', 'print the messages of a topic (--once: one; --field a.b: one field)',
            'mo2mo echo /follower/joint_states --once', run, add_arguments, rank=11)
