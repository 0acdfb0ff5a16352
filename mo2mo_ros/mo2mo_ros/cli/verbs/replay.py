"""mo2mo replay: the controller's ~/replay action (motion copy of a bag's leader trajectory),
with a progress bar from its feedback; Ctrl-C cancels the goal."""
from __future__ import annotations

from pathlib import Path

from mo2mo_ros.cli.registry import CliError, Verb
from mo2mo_ros.core.names import LEADER, motion_topic


def add_arguments(parser) -> None:
    parser.add_argument('bag', metavar='BAG', type=Path, help='rosbag2 folder of the trajectory')
    parser.add_argument('--topic', default='', help='trajectory topic in the bag, relative: in '
                        "the controller's namespace (default: its trajectory_topic, "
                        f"{motion_topic(LEADER)})")
    parser.add_argument('--ease-in', type=float, default=0.0, metavar='S',
                        help='[s] move to the trajectory start (default: the controller\'s)')
    parser.add_argument('--record', metavar='NAME',
                        help="also record the replay into the recorder's bag NAME")
    parser.add_argument('--result-timeout', type=float, default=900.0, metavar='S',
                        help='[s of loop time] longest wait for the result (default: %(default)s)')


def run(args) -> int:
    from mo2mo_msgs.action import Replay
    from mo2mo_msgs.srv import StartRecording

    from mo2mo_ros.cli.ros import session, wait_for, wait_status
    from mo2mo_ros.client.console import Progress, stop_request
    if not (args.bag / 'metadata.yaml').is_file():
        raise CliError(f'{args.bag} is no rosbag2 folder (no metadata.yaml)')
    goal = Replay.Goal(trajectory_bag=str(args.bag.resolve()), topic=args.topic,
                       ease_in_duration=args.ease_in)
    with session(args, 'replay') as client:
        wait_status(args, client)
        servers = [client.replay] + ([client.start_recording, client.stop_recording]
                                     if args.record else [])
        wait_for(args, client, *servers)
        if args.record:
            started = client.call(client.start_recording, StartRecording.Request(
                bag_name=args.record, skill='generated', task='', trial=-1))
            if not started.success:
                raise CliError(f'recorder refused {args.record}: {started.message}')
        progress = Progress(f'replay {args.bag.name}')
        handle = None
        try:
            handle = client.watch.send_goal(client.replay, goal, args.timeout,
                                            feedback_callback=progress)
            if not handle.accepted:
                raise CliError(f'replay of {args.bag} refused (is another replay running?)')
            result = client.wait(handle.get_result_async(), args.result_timeout,
                                 'replay result').result
            progress.close()            # the bar's line is cleared before the result's
            if result.success:
                print(result.message)   # the duration, rms position and force errors; then the bag
        except KeyboardInterrupt:
            progress.close()
            if handle is not None and handle.accepted:
                client.wait(handle.cancel_goal_async(), args.timeout, 'cancel')
                # the controller eases the follower out (lifts, rests), then ends the goal
                ended = client.wait(handle.get_result_async(), args.result_timeout,
                                    'replay result after the cancel').result
                print(ended.message)
            return 130
        finally:
            progress.close()
            if args.record:
                stopped = client.call(client.stop_recording, stop_request())
                print(f'bag: {stopped.bag_path}')
    if not result.success:
        raise CliError(f'replay failed: {result.message}')
    return 0


VERB = Verb('replay', "motion-copy replay of a bag's leader trajectory (Ctrl-C cancels)",
            'mo2mo replay output/graph/translations/translated_non-expert_ei_1 --record replay_1',
            run, add_arguments, rank=5)
