"""mo2mo replay: the controller's ~/replay action (motion copy of a bag's leader trajectory),
with a progress bar from its feedback. Ctrl-C (or SIGTERM) cancels the goal and waits, saying
so, for the controller to ease the follower out and both robots to rest; a --record bag of a
replay that did not end is labelled cut short (complete: false); exit 130.

A replay refused or failed (nothing replayed whole) says the controller's reason in one line,
exit 1, and its --record bag is removed: no `bag:` is printed and a retry under the same name
is not refused because the bag exists. The bag's folder and topic are checked here first."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from mo2mo_ros.cli.registry import CliError, Verb
from mo2mo_ros.core.names import LEADER, motion_topic


def finite_seconds(text: str) -> float:
    """--ease-in: a finite duration >= 0 (0: the controller's); NaN, inf or < 0 refused."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number of seconds') from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(
            f'{text} s: give a finite duration >= 0 (0: the controller\'s ease_in_duration)')
    return value


def add_arguments(parser) -> None:
    parser.add_argument('bag', metavar='BAG', type=Path, help='rosbag2 folder of the trajectory')
    parser.add_argument('--topic', default='', help='trajectory topic in the bag, relative: in '
                        "the controller's namespace (default: its trajectory_topic, "
                        f"{motion_topic(LEADER)})")
    parser.add_argument('--ease-in', type=finite_seconds, default=0.0, metavar='S',
                        help='[s] move to the trajectory start, finite, >= 0 (default 0: the '
                             "controller's ease_in_duration)")
    parser.add_argument('--record', metavar='NAME',
                        help="also record the replay into the recorder's bag NAME")
    parser.add_argument('--result-timeout', type=float, default=900.0, metavar='S',
                        help='[s of loop time] longest wait for the result (default: %(default)s)')


def check_bag(bag: Path, topic: str) -> None:
    """CliError, saying why and what to give, unless bag is a readable rosbag2 folder holding
    topic (given: relative names are the graph's namespace's, so its tail is matched) or, with
    none given, a RobotState topic for the controller's trajectory_topic."""
    from mo2mo_ros.bags import BagError, topic_names
    from mo2mo_ros.bags.codec import ROBOT_STATE_TYPE
    if not bag.exists():
        raise CliError(f'no bag {bag}: no such folder (give a rosbag2 folder, with its '
                       'metadata.yaml; mo2mo bag info BAG shows one)')
    if not (bag / 'metadata.yaml').is_file():
        raise CliError(f'{bag} is no rosbag2 folder (no metadata.yaml)')
    try:
        topics = topic_names(bag)
    except (BagError, OSError) as error:
        raise CliError(f'{bag}: {error}') from None
    if topic:
        wanted = topic if topic.startswith('/') else '/' + topic
        if not any(name == wanted or (not topic.startswith('/') and name.endswith(wanted))
                   for name in topics):
            raise CliError(f'{bag} has no topic {topic} (--topic; it has: '
                           f'{", ".join(sorted(topics)) or "none"})')
    elif ROBOT_STATE_TYPE not in topics.values():
        raise CliError(f'{bag} has no {ROBOT_STATE_TYPE} topic to replay (it has: '
                       f'{", ".join(sorted(topics)) or "none"})')


def run(args) -> int:
    from mo2mo_msgs.action import Replay
    from mo2mo_msgs.srv import StartRecording

    from mo2mo_ros.cli.ros import session, wait_for, wait_status
    from mo2mo_ros.cli.reasons import Reasons
    from mo2mo_ros.client.console import (GoalInterrupted, GoalRefused, Progress,
                                          discard_recording, finish_recording, interrupts_held)
    from mo2mo_ros.control.loop import ESTOP_LATCHED
    check_bag(args.bag, args.topic)
    goal = Replay.Goal(trajectory_bag=str(args.bag.resolve()), topic=args.topic,
                       ease_in_duration=args.ease_in)
    with session(args, 'replay') as client:
        reasons = Reasons(client, args.ns)   # before the goal: the controller's logged refusal
        wait_status(args, client)
        servers = [client.replay] + ([client.start_recording, client.stop_recording,
                                      client.abandon_recording] if args.record else [])
        wait_for(args, client, *servers)
        if args.record:
            with interrupts_held() as pending:   # a recording started is a recording owned
                started = client.call(client.start_recording, StartRecording.Request(
                    bag_name=args.record, skill='generated', task='', trial=-1))
            if not started.success:
                raise CliError(f'recorder refused {args.record}: {started.message}')
            if pending:
                finish_recording(client, False, print)
                raise KeyboardInterrupt(pending[0])
        progress = Progress(f'replay {args.bag.name}')
        whole = interrupted = False
        try:
            result = client.run_action(
                client.replay, goal, args.result_timeout, on_feedback=progress,
                what=f'replay of {args.bag.name}', say=progress.clearing(print), goal_timeout=args.timeout,
                refused=f'replay of {args.bag} refused (is another replay running, or the '
                        'e-stop latched? mo2mo status)')
            progress.close()            # the bar's line is cleared before the result's
            whole = result.success
            if result.success:
                print(result.message)   # the duration, rms position and force errors; then the bag
        except GoalInterrupted as stopped_goal:
            whole, interrupted = stopped_goal.whole, True
            raise
        except GoalRefused as error:    # a rejection: the reason is in the controller's log
            status = client.watch.status
            if status is not None and status.message.startswith(ESTOP_LATCHED):
                raise CliError(f'replay of {args.bag} refused: {status.message}') from None
            why = reasons.reason('bilateral_controller', 'replay refused:')
            raise CliError(f'replay of {args.bag} refused: {why}' if why else str(error)) \
                from None
        except RuntimeError as error:   # a stall: one line, the latch's reason if any
            status = client.watch.status
            if status is not None and status.message.startswith(ESTOP_LATCHED):
                raise CliError(f'replay of {args.bag} refused: {status.message}') from None
            raise CliError((str(error).strip().splitlines() or [type(error).__name__])[0]) \
                from None
        finally:
            progress.close()
            if args.record:
                if whole:
                    stopped = finish_recording(client, True, print)
                    if stopped is not None:
                        print(f'bag: {stopped.bag_path}')
                elif interrupted:       # cut short, labelled so (what moved is kept)
                    finish_recording(client, False, print)
                else:                   # refused or failed: no bag left (a retry is not refused)
                    discard_recording(client, print)
    if not result.success:
        raise CliError(f'replay failed: {result.message}')
    return 0


VERB = Verb('replay', "motion-copy replay of a bag's leader trajectory (Ctrl-C cancels)",
            'mo2mo replay output/graph/translations/translated_non-expert_ei_1 --record replay_1',
            run, add_arguments, rank=5)
