"""Node parameters: code defaults equal the shipped YAML, impossible values are refused at start
(in-process, and by an executable that exits 1 with the message) and when set while running
(over the node's real parameter services), and only what a node re-reads is writable."""
import math
import os
from pathlib import Path
import subprocess

import pytest
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
import yaml

from mo2mo_ros.nodes.bilateral_controller import BilateralControllerNode
from mo2mo_ros.nodes.motion_copy_system import section_node
from mo2mo_ros.nodes.operator import OperatorNode
from mo2mo_ros.nodes.params import ParameterError
from mo2mo_ros.nodes.recorder import RecorderNode
from mo2mo_ros.nodes.sim_robot import SimRobotNode
from mo2mo_ros.nodes.translator import TranslatorNode
from mo2mo_ros.testing import wait_until
from mo2mo_ros.tools.processes import NodeProcess, ros2_run_path

CONFIG = Path(__file__).resolve().parents[1] / 'config'

# parameters file -> (node class, the overrides that make it the node the file configures)
SHIPPED = {
    'sim_leader.yaml': (SimRobotNode, {'role': 'leader'}),   # role-dependent defaults follow role
    'sim_follower.yaml': (SimRobotNode, {'role': 'follower'}),
    'bilateral_controller.yaml': (BilateralControllerNode, {}),
    'operator.yaml': (OperatorNode, {}),
    'recorder.yaml': (RecorderNode, {}),
    'translator.yaml': (TranslatorNode, {}),
}
# rclpy's own, on every node (use_sim_time: the deployment's choice, default false)
RCLPY_PARAMETERS = {'use_sim_time', 'start_type_description_service'}
# What a node re-reads while running: the only writable parameters (the rest are read-only).
WRITABLE = {
    SimRobotNode: {'command_timeout', 'stall_timeout', 'max_hand_force', 'max_step_periods'},
    BilateralControllerNode: {'watchdog_periods', 'stall_timeout', 'peer_timeout', 'sync_duration',
                              'ease_in_duration', 'ease_out_lift', 'trajectory_topic',
                              'replay_max_force', 'replay_max_speed', 'replay_max_acceleration',
                              'replay_max_duration', 'hold_timeout'},
    OperatorNode: {'origin', 'size', 'rest', 'hold_between_trials', 'peer_timeout'},
    RecorderNode: {'output_dir', 'compression', 'max_bag_duration', 'max_bag_size', 'flush_period',
                   'max_queue', 'disk_warn_mb', 'topics', 'topic_regex', 'exclude_regex'},
    TranslatorNode: {'output_dir', 'topic', 'max_duration', 'max_messages', 'max_input_size'},
}


def shipped_parameters(file_name: str) -> tuple[str, dict]:
    """(fully qualified node name, ros__parameters) of a parameters file in config/."""
    (name, section), = yaml.safe_load((CONFIG / file_name).read_text()).items()
    return section_node(name), section['ros__parameters']


def plain(value):
    return list(value) if hasattr(value, '__len__') and not isinstance(value, str) else value


@pytest.mark.parametrize('file_name', sorted(SHIPPED))
def test_code_defaults_equal_the_shipped_yaml(ros, file_name, monkeypatch):
    monkeypatch.delenv('MO2MO_OUTPUT_DIR', raising=False)   # the translator's output_dir default
    node_class, overrides = SHIPPED[file_name]
    name, shipped = shipped_parameters(file_name)
    namespace = name.rsplit('/', 1)[0] if name.startswith('/') else '/'
    node = ros.add(node_class, namespace=namespace or '/',   # no parameters file
                   parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    differ = {}
    for key, value in shipped.items():
        if key in RCLPY_PARAMETERS:
            continue
        assert node.has_parameter(key), f'{file_name} sets {key}, which {node_class.__name__} lacks'
        declared = node.get_parameter(key)
        same_type = declared.type_ == Parameter.Type.from_parameter_value(value)
        if not same_type or plain(declared.value) != value:
            differ[key] = (plain(declared.value), value)
    assert not differ, f'code default vs {file_name}: {differ}'

    # every parameter is described, and only the ones the node re-reads are writable
    names = [n for n in node.get_parameters_by_prefix('') if n not in RCLPY_PARAMETERS]
    writable = set()
    for descriptor in node.describe_parameters(names):
        assert descriptor.description, f'{descriptor.name} has no description'
        assert descriptor.additional_constraints.startswith('allowed: '), descriptor
        if not descriptor.read_only:
            writable.add(descriptor.name)
    assert writable == WRITABLE[node_class]


def refused(ros, node_class, **values) -> str:
    with pytest.raises(ParameterError) as error:
        node_class(context=ros.context, namespace='refused',
                   parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
    return str(error.value)


# (node, parameters it is started with, what the refusal must say) - #13 item 8 and kin
START_REFUSALS = [
    (SimRobotNode, dict(paper_stiffness=-1000.0), ['paper_stiffness = -1000.0', 'allowed > 0 N/m']),
    (SimRobotNode, dict(paper_stiffness=0.0), ['paper_stiffness = 0.0', 'allowed > 0 N/m']),
    (SimRobotNode, dict(paper_damping=-50.0), ['paper_damping = -50.0', 'allowed >= 0 N s/m']),
    (SimRobotNode, dict(paper_friction=-1.0), ['paper_friction = -1.0', 'allowed >= 0']),
    (SimRobotNode, dict(home=[0.145, 0.055, 0.5]), ['home = [0.145, 0.055, 0.5]', '(z = 0.5)',
                                                     'z in [-0.02, 0.08]', 'joint ranges']),
    (SimRobotNode, dict(home=[0.3, 0.055, 0.02]), ['(x = 0.3)', 'x in [-0.02, 0.22]']),
    (SimRobotNode, dict(home=[0.1, 0.1]), ['home', '2 element(s)', '3 elements']),
    (SimRobotNode, dict(command_timeout=-1.0), ['command_timeout = -1.0', 'allowed > 0 s']),
    (SimRobotNode, dict(republish_period=0.0), ['republish_period = 0.0', '> 0 s']),
    (SimRobotNode, dict(stall_timeout=-1.0), ['stall_timeout = -1.0', '> 0 s']),
    (SimRobotNode, dict(control_period=0.0), ['control_period = 0.0', 'in (0, 1] s']),
    (SimRobotNode, dict(control_period=0.00015), ['control_period', 'whole multiple']),
    (SimRobotNode, dict(role='bogus'), ["role = 'bogus'", "one of 'leader', 'follower'"]),
    (SimRobotNode, dict(encoder_noise=math.nan), ['encoder_noise = nan', 'not finite']),
    (SimRobotNode, dict(paper_stiffness=1000), ['paper_stiffness = 1000 is integer', 'write 1000.0']),
    (BilateralControllerNode, dict(kp=-1200.0), ['kp = -1200.0', 'allowed >= 0 1/s^2']),
    (BilateralControllerNode, dict(kd=-70.0), ['kd = -70.0', '>= 0 1/s']),
    (BilateralControllerNode, dict(workspace_min=[0.3, -0.01, -0.015]),
     ['workspace_min = [0.3, -0.01, -0.015] must be below workspace_max', 'not on x']),
    (BilateralControllerNode, dict(watchdog_periods=-1), ['watchdog_periods = -1', '>= 1 periods']),
    (BilateralControllerNode, dict(watchdog_periods=0), ['watchdog_periods = 0', '>= 1 periods']),
    (BilateralControllerNode, dict(max_force=-5.0), ['max_force = -5.0', 'allowed > 0 N']),
    (BilateralControllerNode, dict(nominal_mass=[0.0, 0.0, 0.0]), ['nominal_mass', 'each > 0 kg']),
    (BilateralControllerNode, dict(nominal_mass=[1.2, 0.0, 0.3]), ['(y = 0.0)', 'each > 0 kg']),
    (BilateralControllerNode, dict(control_period=0.0),   # was ZeroDivisionError
     ['control_period = 0.0', 'in (0, 1] s']),
    (BilateralControllerNode, dict(stall_timeout=0.0), ['stall_timeout = 0.0', 'in [0.1, 60] s']),
    (BilateralControllerNode, dict(kp=math.inf), ['kp = inf', 'not finite']),
    (BilateralControllerNode, dict(robots=['leader']), ['must include the follower']),
    (RecorderNode, dict(queue_depth=-5), ['queue_depth = -5', 'allowed >= 1 messages']),
    (RecorderNode, dict(flush_period=-1.0), ['flush_period = -1.0', 'allowed > 0 s']),
    (RecorderNode, dict(compression='rar'), ["compression = 'rar'", "'lz4', 'none', 'zstd'"]),
    (RecorderNode, dict(topic_regex='(unclosed'), ['topic_regex', 'not a regular expression']),
    (TranslatorNode, dict(device='bogus'), ["device = 'bogus'", 'cpu, cuda or cuda:<index>']),
    (TranslatorNode, dict(max_duration=0.0), ['max_duration = 0.0', 'in (0, 1800] s']),
    (TranslatorNode, dict(max_duration=3600.0), ['max_duration = 3600.0', 'in (0, 1800] s']),
    (TranslatorNode, dict(max_messages=10**9), ['max_messages = 1000000000', 'in [1, 2000000]']),
    (OperatorNode, dict(size=-1.0), ['size = -1.0', 'in (0, 0.24] m']),
    (OperatorNode, dict(origin=[0.1, 1.0]), ['origin', '(y = 1.0)']),
]


@pytest.mark.parametrize('node_class, values, words', START_REFUSALS,
                         ids=[f'{c.__name__}-{"-".join(v)}' for c, v, _ in START_REFUSALS])
def test_impossible_values_are_refused_at_start_naming_the_parameter_and_what_is_allowed(
        ros, node_class, values, words):
    message = refused(ros, node_class, **values)
    for word in words:
        assert word in message, message


def test_every_refused_parameter_is_named_at_once(ros):
    message = refused(ros, BilateralControllerNode, kp=-1.0, nominal_mass=[0.0, 0.7, 0.3],
                      watchdog_periods=0)
    assert all(name in message for name in ('kp = -1.0', 'nominal_mass', 'watchdog_periods = 0'))


@pytest.mark.parametrize('executable, ros_args, words', [
    ('sim_robot', ['-r', '__ns:=/follower', '--params-file', str(CONFIG / 'sim_follower.yaml'),
                   '-p', 'paper_stiffness:=-5.0'], ['paper_stiffness = -5.0', 'allowed > 0 N/m']),
    ('bilateral_controller', ['--params-file', str(CONFIG / 'bilateral_controller.yaml'),
                              '-p', 'control_period:=0.0'], ['control_period = 0.0', 'in (0, 1] s']),
    ('recorder', ['-p', 'queue_depth:=-5'], ['queue_depth = -5', '>= 1 messages']),
])
def test_an_executable_started_with_an_impossible_value_exits_1_with_the_message(
        executable, ros_args, words, tmp_path):
    result = subprocess.run([str(ros2_run_path('mo2mo_ros', executable)), '--ros-args', *ros_args],
                            capture_output=True, text=True, timeout=60,
                            env=dict(os.environ, ROS_LOG_DIR=str(tmp_path)))
    assert result.returncode == 1, (result.returncode, result.stdout, result.stderr)
    assert f'[FATAL] [{executable}]: cannot start:' in result.stderr, result.stderr
    for word in words:
        assert word in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr + result.stdout, result.stderr


# --- set while running, over the node's parameter services ------------------------------------
class RemoteParameters:
    """Another node's parameters through its services, as `ros2 param` reaches them."""

    def __init__(self, ros, probe, node_name: str):
        self.client = AsyncParameterClient(probe, node_name)
        assert self.client.wait_for_services(timeout_sec=20), node_name

    @staticmethod
    def _wait(future):
        wait_until(future.done, 20, what='a parameter service answer')
        return future.result()

    def set(self, name, value):
        result, = self._wait(self.client.set_parameters([Parameter(name, value=value)])).results
        return result

    def get(self, name):
        value, = self._wait(self.client.get_parameters([name])).values
        return plain(parameter_value_to_python(value))

    def describe(self, name):
        descriptor, = self._wait(self.client.describe_parameters([name])).descriptors
        return descriptor


def assert_refused(remote, name, value, reason_words=()):
    before = remote.get(name)
    result = remote.set(name, value)
    assert not result.successful, (name, value)
    for word in reason_words:
        assert word in result.reason, result.reason
    assert remote.get(name) == before, f'{name} changed after a refused set'


def test_a_live_set_out_of_range_or_of_a_read_only_parameter_is_refused_and_the_value_stays(ros):
    robot = ros.add(SimRobotNode, namespace='follower', parameter_overrides=[
        Parameter('role', value='follower'), Parameter('publish_clock', value=False)])
    remote = RemoteParameters(ros, ros.node('param_probe'), '/follower/sim_robot')

    # `ros2 param set /follower/sim_robot paper_stiffness -5.0`: refused, nothing changes
    assert_refused(remote, 'paper_stiffness', -5.0, ['read-only'])
    assert_refused(remote, 'paper_stiffness', 2000.0, ['read-only'])   # applied at start only
    assert_refused(remote, 'home', [0.1, 0.1, 0.02], ['read-only'])
    assert remote.get('paper_stiffness') == 1000.0
    descriptor = remote.describe('paper_stiffness')
    assert descriptor.read_only and 'N/m' in descriptor.description
    assert descriptor.floating_point_range[0].from_value == 0.0

    # writable ones: refused out of range (by the range, by the callback at an open bound) ...
    assert_refused(remote, 'command_timeout', -1.0)
    assert_refused(remote, 'command_timeout', 0.0, ['command_timeout = 0.0', 'allowed > 0 s'])
    assert_refused(remote, 'command_timeout', math.nan)
    assert_refused(remote, 'max_step_periods', 0)
    assert_refused(remote, 'max_hand_force', 10)   # wrong type
    assert robot.command_timeout == 0.05 and robot.max_step_periods == 100000
    # ... and applied at once within it
    assert remote.set('command_timeout', 0.1).successful
    assert remote.set('max_hand_force', 20.0).successful
    assert remote.set('max_step_periods', 50).successful
    wait_until(lambda: robot.hand_max == (20.0,) * 3, 5, what='max_hand_force to apply')
    assert robot.command_timeout == 0.1 and robot.max_step_periods == 50
    assert remote.get('command_timeout') == 0.1


def test_controller_and_recorder_refuse_what_they_cannot_apply_and_apply_the_rest(ros, tmp_path):
    controller = ros.add(BilateralControllerNode, parameter_overrides=[
        Parameter('robots', value=['follower']), Parameter('mode', value='idle')])
    recorder = ros.add(RecorderNode, parameter_overrides=[Parameter('output_dir', value=str(tmp_path))])
    probe = ros.node('param_probe')

    remote = RemoteParameters(ros, probe, '/bilateral_controller')
    for name, value in (('kp', -1200.0), ('kp', 1000.0), ('workspace_min', [0.3, 0.0, 0.0]),
                        ('max_force', -5.0), ('control_period', 0.0), ('mode', 'bilateral')):
        assert_refused(remote, name, value, ['read-only'])
    assert_refused(remote, 'watchdog_periods', 0)
    assert_refused(remote, 'replay_max_force', 0.0, ['replay_max_force = 0.0', 'in (0, 20] N'])
    assert_refused(remote, 'trajectory_topic', 'motion//leader', ['trajectory_topic'])
    assert remote.set('replay_max_force', 5.0).successful
    assert remote.set('watchdog_periods', 300).successful
    wait_until(lambda: controller.replay_limits.max_force == 5.0, 5, what='replay_max_force')
    assert controller.watchdog_periods == 300 and controller.config.kp == 1200.0

    remote = RemoteParameters(ros, probe, '/recorder')
    assert_refused(remote, 'queue_depth', 0, ['read-only'])
    assert_refused(remote, 'flush_period', 0.0, ['flush_period = 0.0', '> 0 s'])
    assert_refused(remote, 'compression', 'rar', ["'lz4', 'none', 'zstd'"])
    assert remote.set('flush_period', 0.2).successful
    assert remote.set('compression', 'zstd').successful
    wait_until(lambda: recorder.compression == 'zstd', 5, what='compression to apply')
    assert recorder.flush_period == 0.2


def test_a_shipped_file_configures_a_node_process_in_any_namespace(ros, tmp_path):
    """`ros2 run mo2mo_ros sim_robot --ros-args -r __ns:=/pair2/leader --params-file
    config/sim_leader.yaml`: the file's /**/leader/sim_robot section reaches a second pair's node
    (a key of the full name, /leader/sim_robot, would leave it the code's defaults)."""
    process = NodeProcess('sim_robot', ['-r', '__ns:=/pair2/leader', '--params-file',
                                        str(CONFIG / 'sim_leader.yaml')], tmp_path / 'sim.log')
    try:
        remote = RemoteParameters(ros, ros.node('pair_probe'), '/pair2/leader/sim_robot')
        _, shipped = shipped_parameters('sim_leader.yaml')
        assert remote.get('role') == shipped['role'] == 'leader'     # the code's default: follower
        assert remote.get('lockstep_inputs') == shipped['lockstep_inputs'] == ['command', 'hand']
    finally:
        assert process.stop(timeout=20) == 0, process.log_tail()
