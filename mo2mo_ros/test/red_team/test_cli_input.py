"""The command line's smaller inputs (issue 29, item 10): a clear refusal or a documented
conversion, never a forever wait.

- `--timeout nan`, `inf`, 0 or negative is refused at once (exit 2, one line naming --timeout),
  not taken as a deadline that never passes; with no graph a finite one ends in its time.
- `mo2mo params set NODE PARAM 10` or `1e9` on a double parameter sets that double (the verb's
  help says so); a non-number on a double is still refused, naming the type. ROS-free on
  params.converted, and once against a real node over DDS.
(`replay --ease-in nan` is covered in its own module.)
"""
import math
from pathlib import Path
import subprocess
import sys
import time

from rclpy.parameter import get_parameter_value
import pytest

from mo2mo_ros.cli.verbs.params import converted

MO2MO = Path(sys.executable).parent / 'mo2mo'
DOUBLE, INTEGER, STRING, DOUBLE_ARRAY = 3, 2, 4, 8   # rcl_interfaces/msg/ParameterType


def mo2mo(*args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([str(MO2MO), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize('value', ['nan', 'inf', '-inf', '-1', '0', 'soon'])
def test_a_timeout_that_is_not_a_wait_is_refused_at_once(value):
    began = time.monotonic()
    result = mo2mo('status', f'--timeout={value}', timeout=60)   # = : '-1' is not an option
    assert result.returncode == 2, (result.stdout, result.stderr)
    line, = result.stderr.strip().splitlines()
    assert line.startswith('mo2mo status: argument --timeout:') and value in line, line
    assert 'Traceback' not in result.stderr
    assert time.monotonic() - began < 30    # refused, not waited on (a process start only)


def test_a_finite_timeout_with_no_graph_ends_in_its_time():
    began = time.monotonic()
    result = mo2mo('status', '--timeout', '2', '--ns', '/no_graph_here_29', timeout=90)
    assert result.returncode == 1 and 'after 2 s' in result.stderr, result.stderr
    assert time.monotonic() - began < 60


@pytest.mark.parametrize('text, number', [('10', 10.0), ('1e9', 1e9), ('-3', -3.0),
                                          ('1.5', 1.5), ('2E-3', 2e-3)])
def test_a_number_on_a_double_parameter_is_that_double(text, number):
    value = converted('kp', text, get_parameter_value(text), DOUBLE)
    assert value.type == DOUBLE and value.double_value == number
    assert value.integer_value == 0 and value.string_value == ''


def test_integers_on_a_double_array_are_doubles_and_other_types_are_left_to_the_node():
    value = converted('gains', '[1, 2, 3]', get_parameter_value('[1, 2, 3]'), DOUBLE_ARRAY)
    assert value.type == DOUBLE_ARRAY and list(value.double_array_value) == [1.0, 2.0, 3.0]
    for declared in (INTEGER, STRING, 0):   # an integer, a string, a dynamically typed one
        value = converted('n', '10', get_parameter_value('10'), declared)
        assert value.type == INTEGER and value.integer_value == 10
    value = converted('kp', 'nan', get_parameter_value('nan'), DOUBLE)   # a double: the node
    assert value.type == DOUBLE and math.isnan(value.double_value)      # refuses it itself


@pytest.mark.parametrize('text, kind', [('fast', 'a string'), ('true', 'a bool'),
                                        ('[1, 2]', 'an integer array')])
def test_a_non_number_on_a_double_is_refused_naming_the_type(text, kind):
    with pytest.raises(ValueError, match=rf'kp is a double parameter: .*{text!r}'.replace('[', r'\[')) \
            as refused:
        converted('kp', text, get_parameter_value(text), DOUBLE)
    assert 'double' in str(refused.value)
    if text != 'fast':
        assert kind in str(refused.value)


def test_params_set_converts_an_integer_on_a_double_of_a_live_node(ros):
    from rcl_interfaces.msg import ParameterDescriptor
    node = ros.node('params_target_29')
    node.declare_parameter('gain', 1.5, ParameterDescriptor(description='a double'))
    node.declare_parameter('count', 3)
    for text, number in (('10', 10.0), ('1e9', 1e9)):
        result = mo2mo('params', 'set', '/params_target_29', 'gain', text, '--timeout', 60)
        assert result.returncode == 0, result.stderr
        assert node.get_parameter('gain').value == number
        assert isinstance(node.get_parameter('gain').value, float)
    result = mo2mo('params', 'set', '/params_target_29', 'gain', 'fast', '--timeout', 60)
    assert result.returncode == 1 and 'Traceback' not in result.stderr
    assert 'gain is a double parameter' in result.stderr and "'fast'" in result.stderr
    assert node.get_parameter('gain').value == 1e9           # unchanged by the refusal
    result = mo2mo('params', 'set', '/params_target_29', 'count', '2.5', '--timeout', 60)
    assert result.returncode == 1 and 'count' in result.stderr   # the node's own refusal
    assert node.get_parameter('count').value == 3
