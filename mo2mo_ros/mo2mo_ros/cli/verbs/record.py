"""mo2mo record start|stop: the recorder's ~/start (a labelled bag) and ~/stop.

record start --topics T... / --regex R records those topics instead of the recorder's set (as
`ros2 bag record --topics / --regex`): StartRecording has no field for it, so the recorder's live
parameters topics / topic_regex are set, ~/start called (a recording keeps the selection it
started with) and the parameters set back as they were, Ctrl-C held meanwhile."""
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
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help="start: record these topics (absolute, or relative to the recorder's "
                             "namespace) instead of its topics parameter (config/recorder.yaml)")
    parser.add_argument('--regex', metavar='REGEX',
                        help='start: record the topics fully matching REGEX (with --topics: '
                             'those too) instead of its topics parameter')


def selection(topics, regex) -> dict:
    """The recorder parameters that make one recording record topics and / or what regex
    matches, and nothing else ([''] is its empty topics list: '' items are ignored)."""
    if regex is not None:
        import re
        try:
            re.compile(regex)
        except re.error as error:
            raise CliError(f'--regex {regex!r} is no regular expression: {error}') from None
    return {'topics': list(topics or ['']), 'topic_regex': regex or ''}


def run(args) -> int:
    from diagnostic_msgs.msg import KeyValue
    from mo2mo_msgs.srv import StartRecording
    from mo2mo_ros.client.console import stop_request

    from mo2mo_ros.cli.ros import session, wait_for
    if args.action == 'start' and not args.bag:
        raise CliError('record start needs the bag NAME: mo2mo record start NAME')
    if args.action == 'stop' and args.bag:
        raise CliError('record stop takes no NAME (it stops the running recording)')
    if args.action == 'stop' and (args.topics or args.regex is not None):
        raise CliError('--topics / --regex choose what record start records')
    chosen = (selection(args.topics, args.regex)
              if args.topics or args.regex is not None else None)
    labels = []
    for item in args.label:
        if '=' not in item:
            raise CliError(f'--label {item!r}: write KEY=VALUE')
        k, v = item.split('=', 1)
        labels.append(KeyValue(key=k, value=v))
    with session(args, 'record') as client:
        service = client.start_recording if args.action == 'start' else client.stop_recording
        wait_for(args, client, service)
        request = StartRecording.Request(bag_name=args.bag, skill=args.skill, task=args.task,
                                         trial=args.trial, labels=labels)
        if args.action == 'start' and chosen is not None:
            answer = start_with(args, client, request, chosen)
        elif args.action == 'start':
            answer = client.call(service, request)
        else:
            answer = client.call(service, stop_request())
    if not answer.success:
        raise CliError(f'recorder: {answer.message}')
    print(answer.message)
    print(f'bag: {answer.bag_path}')
    return 0


def start_with(args, client, request, chosen: dict):
    """~/start with the recorder's topic parameters set to chosen for it, then set back."""
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter, parameter_value_to_python

    from mo2mo_ros.cli.ros import resolve, wait_for
    from mo2mo_ros.client.console import interrupts_held
    recorder = resolve(args, 'recorder')
    get = client.create_client(GetParameters, f'{recorder}/get_parameters')
    put = client.create_client(SetParameters, f'{recorder}/set_parameters')
    wait_for(args, client, get, put)

    def set_all(values: dict) -> None:
        answer = client.call(put, SetParameters.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg() for name, value in values.items()]))
        refused = [f'{name}: {result.reason}' for name, result in zip(values, answer.results)
                   if not result.successful]
        if refused:
            raise CliError(f'recorder refused {"; ".join(refused)}')
    with interrupts_held() as pending:   # the recorder's parameters are set back whatever comes
        before = client.call(get, GetParameters.Request(names=list(chosen)))
        previous = {name: parameter_value_to_python(value)
                    for name, value in zip(chosen, before.values)}
        try:
            set_all(chosen)
            answer = client.call(client.start_recording, request)
        finally:
            set_all(previous)
    if pending:
        raise KeyboardInterrupt(pending[0])
    return answer


VERB = Verb('record', "start or stop the recorder's labelled bag",
            'mo2mo record start my_trial --skill expert --task ei --trial 1  (then: mo2mo record stop; '
            '--topics /clock leader/joint_states: only those)',
            run, add_arguments, rank=3)
