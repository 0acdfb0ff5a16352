"""mo2mo hz: the rate of a topic's messages, every (wall) second until Ctrl-C, on ROS time by
default, as the graph runs on sim time (use_sim_time; its loop may run slower or faster than the
wall clock on a busy machine):
  stamps        a topic whose messages start with their stamp (a std_msgs/Header: joint_states,
                the robot states; or a Time: /clock): the rate on those stamps, in sim time
  sim           otherwise, while /clock is published: arrivals timed on the latest /clock
                (`ros2 topic hz` with use_sim_time); --use-sim-time picks it for any topic
  wall          --use-wtime (ros2cli's name; --wall-clock too): arrivals on the wall clock, as
                `mo2mo hz` measured before
A clock that jumps back (a sim restarted) starts the window again; on stamps, a message stamped as
the one before it (a lockstep sim's re-announced state) is counted apart, not in the rate."""
from __future__ import annotations

import time

from mo2mo_ros.cli.registry import CliError, Verb

CLOCKS = ('stamps', 'sim', 'wall')


def add_arguments(parser) -> None:
    parser.add_argument('topic', metavar='TOPIC', help='absolute, or relative to --ns')
    parser.add_argument('--window', type=int, default=1000, metavar='N',
                        help='rate over the last N messages (default: %(default)s)')
    parser.add_argument('--duration', type=float, metavar='S', help='measure S s, then exit')
    clock = parser.add_mutually_exclusive_group()
    clock.add_argument('--use-sim-time', dest='clock', action='store_const', const='sim',
                       help='arrivals on the sim clock (/clock), whatever the messages hold')
    clock.add_argument('--use-wtime', '--wall-clock', dest='clock', action='store_const',
                       const='wall', help='arrivals on the wall clock')
    clock.add_argument('--stamps', dest='clock', action='store_const', const='stamps',
                       help="the messages' own stamps (the default where they have one)")


def clock_of(requested: str | None, stamped: bool, clock_published: bool) -> str:
    """The clock hz measures on: the one asked for, else the stamps where the type has one,
    else the sim clock where /clock is published, else the wall clock."""
    if requested == 'stamps' and not stamped:
        raise CliError('--stamps: its messages start with no std_msgs/Header or Time (drop '
                       '--stamps, or --use-sim-time for their arrivals on /clock)')
    if requested:
        return requested
    return 'stamps' if stamped else 'sim' if clock_published else 'wall'


CLOCK_TEXT = {'stamps': 'their stamps, sim time', 'sim': 'arrivals on /clock, sim time',
              'wall': 'arrivals, wall clock'}


def run(args) -> int:
    from rosgraph_msgs.msg import Clock

    from mo2mo_ros.cli.introspect import Window, cdr_stamp_ns, stamp_field
    from mo2mo_ros.cli.ros import message_class, resolve, session, subscriber_qos, topic_type
    from mo2mo_ros.nodes.common import time_to_ns
    if args.window < 2:
        raise CliError(f'--window {args.window}: a rate takes 2 messages or more')
    topic = resolve(args, args.topic)
    with session(args, 'hz') as client:
        msg_type = message_class(topic_type(args, client, topic))
        stamped = stamp_field(msg_type.get_fields_and_field_types())
        clock = clock_of(args.clock, stamped, bool(client.count_publishers('/clock')))
        window, now_sim = Window(args.window, skip_repeats=clock == 'stamps'), [None]
        if clock == 'sim':
            client.create_subscription(Clock, '/clock',
                                       lambda m: now_sim.__setitem__(0, time_to_ns(m.clock)), 10)
        if clock == 'stamps':
            def arrived(data):
                window.add(cdr_stamp_ns(data) * 1e-9)
        elif clock == 'sim':
            def arrived(_):
                if now_sim[0] is not None:
                    window.add(now_sim[0] * 1e-9)
        else:
            def arrived(_):
                window.add(time.monotonic())
        qos = subscriber_qos(client, topic)
        qos.depth = max(qos.depth, min(args.window, 1000))   # a busy machine: late, not lost
        client.create_subscription(msg_type, topic, arrived, qos, raw=True)
        start = time.monotonic()
        try:
            while args.duration is None or time.monotonic() - start < args.duration:
                time.sleep(min(1.0, args.duration or 1.0))
                measured = window.rate()
                if measured is None:
                    waiting = ' (no /clock yet)' if clock == 'sim' and now_sim[0] is None else ''
                    print(f'{topic}: {len(window.times)} message(s) so far{waiting} '
                          f'({CLOCK_TEXT[clock]})', flush=True)
                    continue
                repeats = f', {window.repeats} repeated stamps not counted' if window.repeats else ''
                print(measured.line(topic, CLOCK_TEXT[clock] + repeats), flush=True)
        except KeyboardInterrupt:
            pass
    return 0


VERB = Verb('hz', 'the rate of a topic, every second (sim time: its stamps or /clock; '
            '--use-wtime: wall clock)', 'mo2mo hz /clock --duration 3',
            run, add_arguments, rank=12)
