"""mo2mo mode [idle|bilateral]: the controller's mode, or switch it (~/set_mode)."""
from __future__ import annotations

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('mode', nargs='?', choices=('idle', 'bilateral'),
                        help='switch to this mode (default: say the mode in force)')


def run(args) -> int:
    from mo2mo_msgs.srv import SetMode

    from mo2mo_ros.cli.ros import session, wait_for, wait_status
    with session(args, 'mode') as client:
        if args.mode is None:
            print(wait_status(args, client).mode)
            return 0
        wait_for(args, client, client.set_mode)
        answer = client.call(client.set_mode, SetMode.Request(mode=args.mode))
    if not answer.success:
        raise CliError(f'mode {args.mode} refused: {answer.message}')
    print(answer.message or f'mode {answer.mode}')
    return 0


VERB = Verb('mode', "the controller's mode, or switch it: idle | bilateral",
            'mo2mo mode bilateral', run, add_arguments, rank=7)
