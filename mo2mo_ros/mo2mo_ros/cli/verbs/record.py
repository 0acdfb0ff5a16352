"""mo2mo record start|stop: the recorder's ~/start (a labelled bag) and ~/stop."""
from __future__ import annotations

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('action', choices=('start', 'stop'))
    parser.add_argument('bag', nargs='?', metavar='NAME',
                        help="start: the bag folder under the recorder's output_dir (must not exist)")
    parser.add_argument('--skill', default='', help='label: expert | non-expert | generated')
    parser.add_argument('--task', default='', help="label: the character written, e.g. ei")
    parser.add_argument('--trial', type=int, default=-1, help='label: trial number')
    parser.add_argument('--label', action='append', default=[], metavar='KEY=VALUE',
                        help='a further label (repeatable)')


def run(args) -> int:
    from diagnostic_msgs.msg import KeyValue
    from mo2mo_msgs.srv import StartRecording
    from mo2mo_ros.client.console import stop_request

    from mo2mo_ros.cli.ros import session, wait_for
    if args.action == 'start' and not args.bag:
        raise CliError('record start needs the bag NAME: mo2mo record start NAME')
    if args.action == 'stop' and args.bag:
        raise CliError('record stop takes no NAME (it stops the running recording)')
    labels = []
    for item in args.label:
        if '=' not in item:
            raise CliError(f'--label {item!r}: write KEY=VALUE')
        k, v = item.split('=', 1)
        labels.append(KeyValue(key=k, value=v))
    with session(args, 'record') as client:
        service = client.start_recording if args.action == 'start' else client.stop_recording
        wait_for(args, client, service)
        if args.action == 'start':
            answer = client.call(service, StartRecording.Request(
                bag_name=args.bag, skill=args.skill, task=args.task, trial=args.trial,
                labels=labels))
        else:
            answer = client.call(service, stop_request())
    if not answer.success:
        raise CliError(f'recorder: {answer.message}')
    print(answer.message)
    print(f'bag: {answer.bag_path}')
    return 0


VERB = Verb('record', "start or stop the recorder's labelled bag",
            'mo2mo record start my_trial --skill expert --task ei --trial 1  (then: mo2mo record stop)',
            run, add_arguments, rank=3)
