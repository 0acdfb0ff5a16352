"""mo2mo mode [idle|bilateral]: the controller's mode, or switch it (~/set_mode).

Switching is the explicit resume after an e-stop: the controller's ~/resume ends the latch
(nothing else does), then ~/set_mode."""
from __future__ import annotations

import sys

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('mode', nargs='?', choices=('idle', 'bilateral'),
                        help='switch to this mode, ending a latched e-stop (default: say the '
                             'mode in force)')


def say_mode(status: dict) -> int:
    from mo2mo_ros.control.loop import ESTOP_LATCHED
    print(status['mode'])
    if status['message'].startswith(ESTOP_LATCHED):   # (stdout: the mode alone)
        print(status['message'], file=sys.stderr)
    return 0


def show(args, via_daemon: bool) -> int:
    from mo2mo_ros.cli.ros import daemon_status, session, to_plain, wait_status
    if via_daemon:
        return say_mode(daemon_status(args, clock=False)['status'])
    with session(args, 'mode') as client:
        return say_mode(to_plain(wait_status(args, client)))


def switch(args, via_daemon: bool) -> int:
    from mo2mo_msgs.srv import SetMode
    from std_srvs.srv import Trigger

    from mo2mo_ros.cli.ros import caller, resolve
    with caller(args, 'mode', via_daemon) as call:
        resumed = call(resolve(args, 'bilateral_controller/resume'), Trigger, Trigger.Request())
        if not resumed.success:
            raise CliError(f'resume refused: {resumed.message}')
        if resumed.message != 'no e-stop latched':
            print(resumed.message)
        answer = call(resolve(args, 'bilateral_controller/set_mode'), SetMode,
                      SetMode.Request(mode=args.mode))
    if not answer.success:
        raise CliError(f'mode {args.mode} refused: {answer.message}')
    print(answer.message or f'mode {answer.mode}')
    return 0


def run(args) -> int:
    from mo2mo_ros.cli.ros import either
    if args.mode is None:
        return either(args, lambda via_daemon: show(args, via_daemon))
    return either(args, lambda via_daemon: switch(args, via_daemon), mutates=True)


VERB = Verb('mode', "the controller's mode, or switch it (ends a latched e-stop): idle | bilateral",
            'mo2mo mode bilateral', run, add_arguments, rank=7)
