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


def run(args) -> int:
    from mo2mo_msgs.srv import SetMode
    from std_srvs.srv import Trigger

    from mo2mo_ros.cli.ros import session, wait_for, wait_status
    from mo2mo_ros.client.console import graph_name
    from mo2mo_ros.core.control_loop import ESTOP_LATCHED
    with session(args, 'mode') as client:
        if args.mode is None:
            status = wait_status(args, client)
            print(status.mode)
            if status.message.startswith(ESTOP_LATCHED):   # (stdout: the mode alone)
                print(status.message, file=sys.stderr)
            return 0
        resume = client.create_client(Trigger, graph_name(client.namespace,
                                                          'bilateral_controller/resume'))
        wait_for(args, client, resume, client.set_mode)
        resumed = client.call(resume, Trigger.Request())
        if not resumed.success:
            raise CliError(f'resume refused: {resumed.message}')
        if resumed.message != 'no e-stop latched':
            print(resumed.message)
        answer = client.call(client.set_mode, SetMode.Request(mode=args.mode))
    if not answer.success:
        raise CliError(f'mode {args.mode} refused: {answer.message}')
    print(answer.message or f'mode {answer.mode}')
    return 0


VERB = Verb('mode', "the controller's mode, or switch it (ends a latched e-stop): idle | bilateral",
            'mo2mo mode bilateral', run, add_arguments, rank=7)
