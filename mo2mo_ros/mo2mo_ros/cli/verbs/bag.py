"""mo2mo bag info|recover: a rosbag2 folder's metadata (topics, counts, duration, labels), read
here; recover: tools/bag_recover (a bag whose recorder was killed; the files it replaces are
kept as <name>.orig, a file that is not MCAP or a bag with nothing to recover is refused);
play: the bag's topics published again on their stamps (as `ros2 bag play`): --rate, --loop,
--clock publishes /clock from them (rosgraph_msgs/Clock), --topics a subset; Ctrl-C stops it
(exit 130). The timing is bags/play.py's; here the publishers."""
from __future__ import annotations

from pathlib import Path

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('action', choices=('info', 'recover', 'play'),
                        help='info: what the bag holds; recover: rebuild the torn MCAP files of '
                             'a killed recording (each original kept as <name>.orig); play: '
                             'publish its topics on their stamps')
    parser.add_argument('bag', metavar='BAG', type=Path, help='rosbag2 folder')
    parser.add_argument('--rate', type=positive, default=1.0,
                        help='play: this many times as fast as recorded (default: %(default)s)')
    parser.add_argument('--loop', action='store_true', help='play: again from the start, '
                        'until Ctrl-C')
    parser.add_argument('--clock', type=positive, nargs='?', const=40.0, metavar='HZ',
                        help='play: publish /clock from the stamps, HZ times a second and at '
                             'each message (default HZ: 40); nodes with use_sim_time follow it')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', help='play: only these')
    parser.add_argument('--delay', type=float, default=1.0, metavar='S',
                        help='play: [s] wait for subscribers to match before the first message '
                             '(default: %(default)s)')
    parser.add_argument('--wait-for-subscribers', type=positive, metavar='S',
                        help='play: before the first message, wait up to S s for a subscriber '
                             'on every played topic (refused if one has none by then)')


def positive(text: str) -> float:
    """An argparse type: a finite number > 0."""
    import argparse
    import math
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'{text}: give a finite number > 0')
    return value


def latched(topic_metadata: dict) -> bool:
    """Whether a bag's topic was offered transient local by every recorded publisher (a latched
    robot_description, /tf_static): played so too, for late subscribers."""
    offers = topic_metadata.get('offered_qos_profiles') or ''
    if isinstance(offers, str):
        import yaml
        offers = yaml.safe_load(offers) or []
    return bool(offers) and all(str(o.get('durability', '')).lower() in ('transient_local', '1')
                                for o in offers if isinstance(o, dict))


def play_bag(args) -> int:
    """bag play: publishers of the bag's topics (and /clock), bags.play's timing."""
    import time

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from mo2mo_ros.cli.ros import message_class
    from mo2mo_ros.client.console import console
    from mo2mo_ros.bags import BagError, read_metadata
    from mo2mo_ros.bags.play import bag_messages, play
    if not (args.bag / 'metadata.yaml').is_file():
        raise CliError(f'{args.bag} is no rosbag2 folder (no metadata.yaml)')
    try:
        topics = {t['topic_metadata']['name']: t['topic_metadata']
                  for t in read_metadata(args.bag).get('topics_with_message_count') or []}
    except (BagError, OSError) as error:
        raise CliError(f'{args.bag}: {error}') from None
    wanted = list(args.topics or topics)
    missing = [t for t in wanted if t not in topics]
    if missing:
        raise CliError(f'{args.bag} has no topic {", ".join(missing)} (--topics; it has: '
                       f'{", ".join(sorted(topics))})')
    if args.clock and '/clock' in wanted:
        wanted.remove('/clock')   # the bag's own /clock would run beside the played one
    classes = {t: message_class(topics[t]['type']) for t in wanted}
    with console(name=f'mo2mo_bag_play_{__import__("os").getpid()}', isolate=False,
                 ros_args=args.ros_args, ros_signal_handlers=False,
                 executor_class=SingleThreadedExecutor) as client:
        publishers = {t: client.create_publisher(classes[t], t, QoSProfile(
            depth=1 if latched(topics[t]) else 100, reliability=ReliabilityPolicy.RELIABLE,
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched(topics[t])
                        else DurabilityPolicy.VOLATILE))) for t in wanted}
        clock = None
        if args.clock:
            from rosgraph_msgs.msg import Clock
            clock_pub = client.create_publisher(Clock, '/clock', 10)

            def clock(time_ns: int) -> None:
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(int(time_ns), 1_000_000_000)
                clock_pub.publish(msg)
        time.sleep(max(args.delay, 0.0))
        if args.wait_for_subscribers:
            deadline = time.monotonic() + args.wait_for_subscribers
            while lonely := [t for t, p in publishers.items() if p.get_subscription_count() < 1]:
                if time.monotonic() > deadline:
                    raise CliError(f'no subscriber of {", ".join(lonely)} after '
                                   f'{args.wait_for_subscribers:g} s (--wait-for-subscribers)')
                time.sleep(0.05)
        try:
            report = play(bag_messages(args.bag, wanted),
                          lambda topic, data: publishers[topic].publish(data), rate=args.rate,
                          loop=args.loop, clock=clock, clock_hz=args.clock or 0.0)
        except BagError as error:
            raise CliError(f'{args.bag}: {error}') from None
    span = (report.last_ns - report.first_ns) * 1e-9
    print(f'played {report.messages} messages of {len(wanted)} topics, {span:.3f} s of the '
          f'bag at rate {args.rate:g}' + (' with /clock' if args.clock else ''))
    return 0


def run(args) -> int:
    from mo2mo_ros.bags import BagError, read_labels, read_metadata, recover_bag
    if args.action == 'play':
        return play_bag(args)
    if args.action == 'recover':   # as tools/bag_recover does, its errors in the CLI's one line
        try:
            print(recover_bag(args.bag))
        except (BagError, OSError) as error:
            raise CliError(f'{args.bag}: {error}') from None
        except Exception as error:  # noqa: BLE001 - a damaged file can fail in any way: say so
            raise CliError(f'{args.bag}: cannot recover ({type(error).__name__}: {error})') \
                from None
        return 0
    try:
        info = read_metadata(args.bag)
        labels = read_labels(args.bag)
    except (BagError, OSError) as error:
        raise CliError(f'{args.bag}: {error}') from None
    duration = info.get('duration', {}).get('nanoseconds', 0) * 1e-9
    start = info.get('starting_time', {}).get('nanoseconds_since_epoch', 0) * 1e-9
    print(f'bag:       {args.bag.resolve()}')
    print(f'storage:   {info.get("storage_identifier", "?")} (rosbag2 metadata v{info.get("version", "?")}), '
          f'files: {", ".join(str(p) for p in info.get("relative_file_paths", []))}')
    print(f'duration:  {duration:.3f} s, start {start:.3f} s')
    print(f'messages:  {info.get("message_count", 0)}')
    print('topics:')
    topics = info.get('topics_with_message_count', [])
    width = max((len(t['topic_metadata']['name']) for t in topics), default=0)
    for t in topics:
        meta = t['topic_metadata']
        print(f'  {meta["name"]:<{width}}  {t["message_count"]:>8}  {meta["type"]}')
    if labels:
        print('labels:    ' + ', '.join(f'{k}={v}' for k, v in labels.items()))
    return 0


VERB = Verb('bag', 'what a bag holds: topics, message counts, duration, labels (recover: mend '
            'one; play: publish it on its stamps)',
            'mo2mo bag info output/graph/bags/expert_ei_1', run, add_arguments, rank=14,
            offline=True)
