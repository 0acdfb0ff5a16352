"""mo2mo hz: the rate of a topic's messages (wall clock), every second until Ctrl-C."""
from __future__ import annotations

import time

from mo2mo_ros.cli.registry import Verb


def add_arguments(parser) -> None:
    parser.add_argument('topic', metavar='TOPIC', help='absolute, or relative to --ns')
    parser.add_argument('--window', type=int, default=1000, metavar='N',
                        help='rate over the last N messages (default: %(default)s)')
    parser.add_argument('--duration', type=float, metavar='S', help='measure S s, then exit')


def run(args) -> int:
    import numpy as np

    from mo2mo_ros.cli.ros import message_class, resolve, session, subscriber_qos, topic_type
    topic = resolve(args, args.topic)
    with session(args, 'hz') as client:
        msg_type = message_class(topic_type(args, client, topic))
        arrivals = []
        client.create_subscription(msg_type, topic, lambda _: arrivals.append(time.monotonic()),
                                   subscriber_qos(client, topic), raw=True)
        start = time.monotonic()
        try:
            while args.duration is None or time.monotonic() - start < args.duration:
                time.sleep(min(1.0, args.duration or 1.0))
                times = np.array(arrivals[-args.window:])
                if len(times) < 2:
                    print(f'{topic}: {len(times)} message(s) so far', flush=True)
                    continue
                gaps = np.diff(times)
                print(f'{topic}: {1.0 / gaps.mean():.1f} Hz  min {gaps.min() * 1e3:.2f} ms  '
                      f'max {gaps.max() * 1e3:.2f} ms  std {gaps.std() * 1e3:.2f} ms  '
                      f'window {len(times)}', flush=True)
        except KeyboardInterrupt:
            pass
    return 0


VERB = Verb('hz', 'the rate of a topic (wall clock), every second', 'mo2mo hz /clock --duration 3',
            run, add_arguments, rank=12)
