"""mo2mo params get|set|dump NODE: a node's parameters over its rcl_interfaces services."""
from __future__ import annotations

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('action', choices=('get', 'set', 'dump'))
    parser.add_argument('node', metavar='NODE', help='e.g. /bilateral_controller (or relative to --ns)')
    parser.add_argument('rest', nargs='*', metavar='NAME [VALUE]',
                        help='get: names (default: all); set: NAME VALUE (VALUE as YAML)')


def nested(values: dict) -> dict:
    """{'a.b': 1} -> {'a': {'b': 1}}, as a parameters file writes it."""
    out = {}
    for name, value in values.items():
        parts = name.split('.')
        here = out
        for part in parts[:-1]:
            here = here.setdefault(part, {})
        here[parts[-1]] = value
    return out


def run(args) -> int:
    import yaml
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
    from rclpy.parameter import get_parameter_value, parameter_value_to_python

    from mo2mo_ros.cli.ros import resolve, session, wait_for
    node = resolve(args, args.node)
    if args.action == 'set' and len(args.rest) != 2:
        raise CliError('params set needs NAME VALUE: mo2mo params set /translator model m.safetensors')
    if args.action == 'dump' and args.rest:
        raise CliError('params dump takes only NODE')
    with session(args, 'params') as client:
        services = {kind: client.create_client(srv, f'{node}/{kind}') for kind, srv in (
            ('list_parameters', ListParameters), ('get_parameters', GetParameters),
            ('set_parameters', SetParameters))}
        try:
            wait_for(args, client, *services.values())
        except CliError as error:
            raise CliError(f'{error} (is {node} the node\'s full name? `mo2mo status` lists them)') \
                from None
        if args.action == 'set':
            name, text = args.rest
            answer = client.call(services['set_parameters'], SetParameters.Request(
                parameters=[ParameterMsg(name=name, value=get_parameter_value(text))]))
            result = answer.results[0]
            if not result.successful:
                raise CliError(f'{node} refused {name}={text}: {result.reason}')
            print(f'{name}: set')
            return 0
        names = list(args.rest)
        if not names:
            listed = client.call(services['list_parameters'], ListParameters.Request())
            names = sorted(listed.result.names)
        answer = client.call(services['get_parameters'], GetParameters.Request(names=names))
        if len(answer.values) != len(names):   # rclpy answers no value at all when one of the
            listed = set(client.call(services['list_parameters'],   # names is not declared
                                     ListParameters.Request()).result.names)
            raise CliError(f'{node} has no parameter '
                           f'{", ".join(n for n in names if n not in listed)} (`mo2mo params get '
                           f'{node}` lists them all)')
    values = {name: parameter_value_to_python(value) for name, value in zip(names, answer.values)}
    missing = [n for n, v in zip(names, answer.values) if v.type == 0]
    if args.action == 'get' and missing and args.rest:
        raise CliError(f'{node} has no parameter {", ".join(missing)}')
    if args.action == 'dump':
        print(yaml.safe_dump({node: {'ros__parameters': nested(values)}}, sort_keys=False,
                             allow_unicode=True).rstrip())
    else:
        for name, value in values.items():
            text = yaml.safe_dump(value, default_flow_style=True, allow_unicode=True)
            print(f'{name}: {text.strip().removesuffix("...").strip()}')
    return 0


VERB = Verb('params', "a node's parameters: get [NAME...], set NAME VALUE, dump (as YAML)",
            'mo2mo params get /bilateral_controller kp control_period', run, add_arguments, rank=13)
