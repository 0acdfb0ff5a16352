"""mo2mo params list|describe|get|set|dump NODE: a node's parameters over its rcl_interfaces
services. list and describe are ros2cli's `ros2 param list` / `describe`: the names; each one's
type, description, constraints (allowed values, ranges) and whether it is read-only."""
from __future__ import annotations

from mo2mo_ros.cli.registry import CliError, Verb


def add_arguments(parser) -> None:
    parser.add_argument('action', choices=('list', 'describe', 'get', 'set', 'dump'))
    parser.add_argument('node', metavar='NODE', help='e.g. /bilateral_controller (or relative to --ns)')
    parser.add_argument('rest', nargs='*', metavar='NAME [VALUE]',
                        help='list: prefixes (default: all); describe: names (at least one); '
                             'get: names (default: all); set: NAME VALUE (VALUE as YAML; on a '
                             'double parameter an integer or a number such as 10, 1e9 or -3 is '
                             'converted to a double, and on a double array a list of integers '
                             'to doubles; anything else on them is refused naming the type)')


#: rcl_interfaces/msg/ParameterType values (the message's constants, without importing ROS)
PARAMETER_TYPES = {0: 'not set', 1: 'bool', 2: 'integer', 3: 'double', 4: 'string',
                   5: 'byte array', 6: 'bool array', 7: 'integer array', 8: 'double array',
                   9: 'string array'}
_INTEGER, _DOUBLE, _STRING, _INTEGER_ARRAY, _DOUBLE_ARRAY = 2, 3, 4, 7, 8


def converted(name: str, text: str, value, declared: int):
    """The rcl_interfaces ParameterValue `value` (get_parameter_value(text): VALUE as YAML) as
    set on a parameter declared as `declared` (a ParameterType; 0 when unknown or dynamically
    typed: `value` as it is). On a double: an integer (10) or a number YAML reads as a string
    (1e9, 1E-3) becomes that double; on a double array: integers become doubles. Anything else
    on a double or a double array raises ValueError naming the type; other types are left to
    the node, which refuses a wrong one with its reason."""
    if declared == _DOUBLE and value.type in (_INTEGER, _STRING):
        try:
            number = float(value.integer_value if value.type == _INTEGER else text)
        except ValueError:
            raise ValueError(f'{name} is a double parameter: {text!r} is not a number (write e.g. '
                             '10, 1.5 or 1e9)') from None
        value.type, value.double_value = _DOUBLE, number
        value.integer_value, value.string_value = 0, ''
    elif declared == _DOUBLE_ARRAY and value.type == _INTEGER_ARRAY:
        value.type, value.double_array_value = _DOUBLE_ARRAY, [float(v) for v in
                                                               value.integer_array_value]
        value.integer_array_value = []
    elif declared in (_DOUBLE, _DOUBLE_ARRAY) and value.type != declared:
        raise ValueError(f'{name} is a {PARAMETER_TYPES[declared]} parameter: {text!r} is '
                         f'{"an" if value.type in (_INTEGER, _INTEGER_ARRAY) else "a"} '
                         f'{PARAMETER_TYPES.get(value.type, "value of another type")}, not a '
                         f'{PARAMETER_TYPES[declared]}')
    return value


def _number(value) -> str:
    return f'{value:g}' if isinstance(value, float) else str(value)


def describe_lines(descriptor) -> list[str]:
    """A rcl_interfaces ParameterDescriptor as `ros2 param describe` prints it: name, type,
    description, constraints (additional constraints, a range with its step), read-only."""
    lines = [f'Parameter name: {descriptor.name}',
             f'  Type: {PARAMETER_TYPES.get(descriptor.type, "unknown")}'
             + (' (dynamically typed)' if descriptor.dynamic_typing else '')]
    if descriptor.description:
        lines.append(f'  Description: {descriptor.description}')
    constraints = []
    if descriptor.additional_constraints:
        constraints.append(f'    {descriptor.additional_constraints}')
    for span in list(descriptor.floating_point_range) + list(descriptor.integer_range):
        constraints += [f'    Min value: {_number(span.from_value)}',
                        f'    Max value: {_number(span.to_value)}']
        if span.step:
            constraints.append(f'    Step: {_number(span.step)}')
    constraints.append(f'    Read only: {"true" if descriptor.read_only else "false"}')
    return lines + ['  Constraints:'] + constraints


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
    from mo2mo_ros.cli.ros import either, resolve
    node = resolve(args, args.node)
    if args.action == 'set' and len(args.rest) != 2:
        raise CliError('params set needs NAME VALUE: mo2mo params set /translator model m.safetensors')
    if args.action == 'dump' and args.rest:
        raise CliError('params dump takes only NODE')
    if args.action == 'describe' and not args.rest:
        raise CliError('params describe needs NAME...: mo2mo params describe /bilateral_controller kp '
                       '(mo2mo params list NODE lists them)')
    return either(args, lambda via_daemon: run_on(args, node, via_daemon),
                  mutates=args.action == 'set')


def run_on(args, node: str, via_daemon: bool) -> int:
    """The verb, its calls through the daemon or from this process (cli/ros.caller)."""
    import yaml
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.srv import (DescribeParameters, GetParameters, ListParameters,
                                    SetParameters)
    from rclpy.parameter import get_parameter_value, parameter_value_to_python

    from mo2mo_ros.cli.ros import caller
    kinds = {'list_parameters': ListParameters, 'get_parameters': GetParameters,
             'set_parameters': SetParameters, 'describe_parameters': DescribeParameters}
    with caller(args, 'params', via_daemon) as raw_call:
        def call(kind, request):
            try:
                return raw_call(f'{node}/{kind}', kinds[kind], request)
            except CliError as error:
                if 'no service' not in str(error):
                    raise
                raise CliError(f'{error} (is {node} the node\'s full name? `mo2mo status` lists '
                               'them)') from None
        if args.action == 'set':
            name, text = args.rest
            described = call('describe_parameters',
                             DescribeParameters.Request(names=[name])).descriptors
            declared = (0 if not described or described[0].dynamic_typing
                        else described[0].type)
            try:
                value = converted(name, text, get_parameter_value(text), declared)
            except ValueError as error:
                raise CliError(f'{node} refused {name}={text}: {error}') from None
            answer = call('set_parameters', SetParameters.Request(
                parameters=[ParameterMsg(name=name, value=value)]))
            result = answer.results[0]
            if not result.successful:
                raise CliError(f'{node} refused {name}={text}: {result.reason}')
            print(f'{name}: set')
            return 0
        if args.action == 'list':
            listed = call('list_parameters', ListParameters.Request(prefixes=list(args.rest)))
            for name in sorted(listed.result.names):
                print(f'  {name}')
            return 0
        if args.action == 'describe':
            listed = set(call('list_parameters', ListParameters.Request()).result.names)
            unknown = [n for n in args.rest if n not in listed]
            if unknown:   # rclpy answers a describe of an undeclared name with an error
                raise CliError(f'{node} has no parameter {", ".join(unknown)} (`mo2mo params '
                               f'list {node}` lists them)')
            described = call('describe_parameters',
                             DescribeParameters.Request(names=list(args.rest)))
            for descriptor in described.descriptors:
                print('\n'.join(describe_lines(descriptor)))
            return 0
        names = list(args.rest)
        if not names:
            listed = call('list_parameters', ListParameters.Request())
            names = sorted(listed.result.names)
        answer = call('get_parameters', GetParameters.Request(names=names))
        if len(answer.values) != len(names):   # rclpy answers no value at all when one of the
            listed = set(call('list_parameters',   # names is not declared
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


VERB = Verb('params', "a node's parameters: list, describe NAME..., get [NAME...], set NAME "
            'VALUE, dump (as YAML)',
            'mo2mo params get /bilateral_controller kp control_period', run, add_arguments, rank=13)
