"""Declared, described and validated node parameters: one table per node, checked at start and on set.

Each node lists its parameters as `Param`s (default, description with units, allowed values) and
declares them with `declare_parameters()`, which

* declares each with a ParameterDescriptor: the description and unit, the allowed values in
  `additional_constraints`, a FloatingPointRange / IntegerRange where the parameter is a number
  with a range (descriptors have no per-element ranges: vectors are checked element by element
  here), and read_only unless the node really re-reads the parameter (`live`);
* refuses the values it was started with when any is out of range, with one ParameterError
  (a ValueError) naming every offending parameter, its value and what is allowed;
* adds an on-set-parameters callback refusing a live change that is not allowed
  (SetParametersResult(successful=False, reason=...)); rclpy itself refuses changes of read-only
  parameters and of the wrong type, and ranges of scalars;
* applies an accepted live change with the node's own setter, after rclpy has stored it.

`live` parameters must each come with their setter (`apply`), and only they: a parameter that
is writable is one the node uses the new value of.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import re
import weakref
from typing import Any, Callable, Mapping, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from mo2mo_ros.core.names import POSITION_AXES

INT64_MIN, INT64_MAX = -2 ** 63, 2 ** 63 - 1

#: A check of several parameters together: values by name -> the problem, or None.
CrossCheck = Callable[[Mapping[str, Any]], 'str | None']


class ParameterError(ValueError):
    """Parameter values a node cannot run with; the message names each and what is allowed."""


def _g(number) -> str:
    return f'{number:g}' if isinstance(number, float) else str(number)


@dataclass(frozen=True)
class Param:
    """One parameter: its default, what it means and which values are allowed.

    low / high: bounds of a number, or of each element of a number array (a sequence gives one
    bound per element); inclusive unless low_open / high_open. choices: the allowed strings (of a
    string, or of each element of a string array). pattern: a regular expression a string (or each
    element) must fullmatch. length / min_length: of an array. check: anything else, value ->
    the problem or None. live: the node re-reads it, so it may be set while running."""
    name: str
    default: Any
    description: str
    unit: str = ''
    low: Any = None
    high: Any = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None
    pattern: str | None = None
    length: int | None = None
    min_length: int = 0
    elements: tuple[str, ...] | None = None   # names of array elements in messages (x, y, z)
    check: Callable[[Any], 'str | None'] | None = None
    allowed_note: str = ''                    # why these bounds (shown after the allowed values)
    live: bool = False

    # --- kind ---------------------------------------------------------------------------------
    @property
    def is_array(self) -> bool:
        return isinstance(self.default, (list, tuple))

    @property
    def is_float(self) -> bool:
        if self.is_array:
            return bool(self.default) and isinstance(self.default[0], float)
        return isinstance(self.default, float)

    @property
    def is_int(self) -> bool:
        item = (self.default[0] if self.default else None) if self.is_array else self.default
        return isinstance(item, int) and not isinstance(item, bool)

    # --- what is allowed ----------------------------------------------------------------------
    def _bound(self, bound, index: int):
        if isinstance(bound, (list, tuple)):
            return bound[index]
        return bound

    def _interval(self, index: int = 0) -> str:
        low, high = self._bound(self.low, index), self._bound(self.high, index)
        if low is not None and high is not None:
            return (f'in {"(" if self.low_open else "["}{_g(low)}, {_g(high)}'
                    f'{")" if self.high_open else "]"}')
        if low is not None:
            return f'{">" if self.low_open else ">="} {_g(low)}'
        if high is not None:
            return f'{"<" if self.high_open else "<="} {_g(high)}'
        return ''

    def _element_name(self, index: int) -> str:
        return self.elements[index] if self.elements and index < len(self.elements) else f'[{index}]'

    def allowed(self) -> str:
        """The allowed values, in words: '> 0 N/m', 'x in [-0.02, 0.22], ... m', ..."""
        parts = []
        if self.choices is not None:
            parts.append('one of ' + ', '.join(repr(c) for c in self.choices))
        if self.pattern is not None and self.choices is None:
            parts.append(f'matching {self.pattern!r}')
        per_element = isinstance(self.low, (list, tuple)) or isinstance(self.high, (list, tuple))
        if per_element:
            count = len(self.low if isinstance(self.low, (list, tuple)) else self.high)
            parts.append(', '.join(f'{self._element_name(i)} {self._interval(i)}' for i in range(count)))
        elif self._interval():
            parts.append(('each ' if self.is_array else '') + self._interval())
        elif self.is_float:
            parts.append('finite')
        text = '; '.join(parts)
        if self.is_array:
            size = (f'{self.length} elements' if self.length is not None
                    else f'at least {self.min_length} element(s)' if self.min_length else '')
            text = ', '.join(t for t in (size, text) if t)
        if self.unit and (self.low is not None or self.high is not None or self.is_float):
            text += f' {self.unit}'
        if self.allowed_note:
            text += f' ({self.allowed_note})'
        return text or 'any'

    # --- checks -------------------------------------------------------------------------------
    def _number_problem(self, value, index: int) -> str | None:
        if isinstance(value, float) and not math.isfinite(value):
            return 'not finite'
        low, high = self._bound(self.low, index), self._bound(self.high, index)
        if low is not None and (value < low or (self.low_open and value == low)):
            return 'out of range'
        if high is not None and (value > high or (self.high_open and value == high)):
            return 'out of range'
        return None

    def _string_problem(self, value: str) -> str | None:
        if self.choices is not None and value not in self.choices:
            return 'not allowed'
        if self.pattern is not None and not re.fullmatch(self.pattern, value):
            return 'not allowed'
        return None

    def problem(self, value) -> str | None:
        """What is wrong with value, naming the parameter and what is allowed; None if fine."""
        shown = _plain(value)

        def refused(what: str) -> str:
            return f'{self.name} = {shown!r} is {what}: allowed {self.allowed()}'

        if self.is_array:
            items = list(shown)
            if self.length is not None and len(items) != self.length:
                return refused(f'{len(items)} element(s)')
            if len(items) < self.min_length:
                return refused(f'{len(items)} element(s)')
            for index, item in enumerate(items):
                if isinstance(item, str):
                    what = self._string_problem(item)
                elif isinstance(item, (int, float)) and not isinstance(item, bool):
                    what = self._number_problem(item, index)
                else:
                    what = None
                if what:
                    return refused(f'{what} ({self._element_name(index)} = {item!r})')
        elif isinstance(value, str):
            what = self._string_problem(value)
            if what:
                return refused(what)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            what = self._number_problem(value, 0)
            if what:
                return refused(what)
        if self.check is not None:
            what = self.check(shown)
            if what:
                return f'{self.name} = {shown!r} is refused: {what}'
        return None

    # --- ROS ----------------------------------------------------------------------------------
    def descriptor(self) -> ParameterDescriptor:
        unit = f' [{self.unit}]' if self.unit else ''
        descriptor = ParameterDescriptor(
            description=f'{self.description}{unit}',
            additional_constraints=f'allowed: {self.allowed()}; ' + (
                'may be set while running' if self.live else 'read-only: restart the node to change'),
            read_only=not self.live)
        scalar_bounds = (not self.is_array and not isinstance(self.low, (list, tuple))
                         and (self.low is not None or self.high is not None))
        if scalar_bounds and self.is_float:
            # closed: an open bound (> 0) is the validation's, the descriptor admits its edge
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.low) if self.low is not None else -math.inf,
                to_value=float(self.high) if self.high is not None else math.inf, step=0.0)]
        elif scalar_bounds and self.is_int:
            low = INT64_MIN if self.low is None else int(self.low) + (1 if self.low_open else 0)
            high = INT64_MAX if self.high is None else int(self.high) - (1 if self.high_open else 0)
            descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
        return descriptor


def _plain(value):
    """A parameter value as Python: arrays (array.array, numpy) as lists."""
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        return value
    return list(value.tolist() if hasattr(value, 'tolist') else value)


def declare_parameters(node, params: Sequence[Param], cross_checks: Sequence[CrossCheck] = (),
                       apply: Mapping[str, Callable[[Any, Any], None] | str] | None = None,
                       lock=None) -> dict[str, Any]:
    """Declare params on node and return their values, or raise ParameterError naming every
    refused one. Afterwards a live set is validated the same way (cross_checks included) and
    applied: apply[name] is the node's setter, the name of the node attribute that holds the
    value or a function (node, value), run under lock if given.

    The callbacks hold the node weakly, and a setter must not close over it either (it gets the
    node as its argument): a cycle node -> callback -> node keeps a destroyed node and all it
    holds until the garbage collector runs. With such cycles the period-mismatch test of
    test_graph_processes, run after test_motion_copy_graph, missed the controller's error on
    /rosout every time; a gc.collect() before it, or these weak references, made it pass."""
    specs = {p.name: p for p in params}
    setters = dict(apply or {})
    live = {p.name for p in params if p.live}
    if set(setters) != live:
        raise TypeError(f'{node.get_name()}: live parameters {sorted(live)} need a setter each, and '
                        f'only they; setters given for {sorted(setters)}')

    values, problems = {}, []
    for spec in params:
        try:
            values[spec.name] = _plain(node.declare_parameter(
                spec.name, spec.default, spec.descriptor()).value)
        except InvalidParameterValueException as error:
            # rclpy's own range check refused it: say it as the rest are said
            requested = _requested(node, spec.name)
            message = spec.problem(requested) if requested is not None else None
            problems.append(message or f'{spec.name}: {error}; allowed {spec.allowed()}')
        except InvalidParameterTypeException:
            requested = _requested(node, spec.name)
            expected = Parameter.Type.from_parameter_value(spec.default).name.lower()
            given = Parameter.Type.from_parameter_value(requested).name.lower()
            hint = f' (write {float(requested)!r})' if given == 'integer' and expected == 'double' else ''
            problems.append(f'{spec.name} = {requested!r} is {given}, not {expected}{hint}: '
                            f'allowed {spec.allowed()}')
    for name, value in values.items():
        message = specs[name].problem(value)
        if message:
            problems.append(message)
    if not problems:
        problems.extend(m for m in (check(values) for check in cross_checks) if m)
    if problems:
        raise ParameterError(f'{node.get_fully_qualified_name()}: parameter(s) refused:\n  '
                             + '\n  '.join(problems))

    node_ref = weakref.ref(node)
    del node   # from here on only through node_ref: no reference cycle node -> callback -> node

    def on_set(parameters) -> SetParametersResult:
        node = node_ref()
        if node is None:
            return SetParametersResult(successful=True)
        changed = {}
        for parameter in parameters:
            spec = specs.get(parameter.name)
            if spec is None:
                continue  # not one of these (use_sim_time, another table's): not ours to refuse
            value = _plain(parameter.value)
            message = spec.problem(value)
            if message:
                return SetParametersResult(successful=False, reason=message)
            changed[parameter.name] = value
        if changed and cross_checks:
            merged = {name: _plain(node.get_parameter(name).value) for name in specs} | changed
            for check in cross_checks:
                message = check(merged)
                if message:
                    return SetParametersResult(successful=False, reason=message)
        return SetParametersResult(successful=True)

    def after_set(parameters) -> None:
        node = node_ref()
        if node is None:
            return
        for parameter in parameters:
            setter = setters.get(parameter.name)
            if setter is None:
                continue
            value = _plain(parameter.value)
            if lock is not None:
                with lock:
                    _call(node, setter, value)
            else:
                _call(node, setter, value)
            node.get_logger().info(f'parameter {parameter.name} set to {value!r}')

    node_ref().add_on_set_parameters_callback(on_set)
    node_ref().add_post_set_parameters_callback(after_set)
    return values


def _requested(node, name: str):
    """The value node was started with for name (a params file, -p, parameter_overrides), if any.
    rclpy keeps it in Node._parameter_overrides; its exceptions do not carry it."""
    requested = getattr(node, '_parameter_overrides', {}).get(name)
    return None if requested is None else _plain(requested.value)


def _call(node, setter, value) -> None:
    if isinstance(setter, str):
        setattr(node, setter, value)
    else:
        setter(node, value)


# --- reusable checks --------------------------------------------------------------------------
def ordered(low_name: str, high_name: str, unit: str = '') -> CrossCheck:
    """values[low_name] < values[high_name] element by element."""
    def check(values) -> str | None:
        low, high = values.get(low_name), values.get(high_name)
        if low is None or high is None:
            return None
        bad = [i for i, (a, b) in enumerate(zip(low, high)) if not a < b]
        if bad:
            axes = ', '.join(POSITION_AXES[i] if len(low) == 3 else str(i) for i in bad)
            return (f'{low_name} = {list(low)} must be below {high_name} = {list(high)} on every '
                    f'axis{" [" + unit + "]" if unit else ""} (not on {axes})')
        return None
    return check


def valid_regex(value: str) -> str | None:
    try:
        re.compile(value)
    except re.error as error:
        return f'not a regular expression ({error})'
    return None


#: A topic name as a parameter holds it: absolute (/motion/leader) or relative to the node's
#: namespace (motion/leader: /pair2/motion/leader for a node in /pair2), tokens as ROS names have
#: them (no ~ or substitutions: the name is the same in every node that reads the parameter)
TOPIC_NAME = r'/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*'


def bag_topic(node, name: str) -> str:
    """The topic a node means by name in a bag (bags hold the absolute names they recorded):
    relative names are the node's namespace's, as its live topics are. ValueError names a bad
    one (a goal's or request's own topic)."""
    if not re.fullmatch(TOPIC_NAME, name):
        raise ValueError(f'topic {name!r} is not a topic name (absolute /..., or relative to '
                         f'the namespace {node.get_namespace()}: letters, digits, _ and /)')
    return node.resolve_topic_name(name)
