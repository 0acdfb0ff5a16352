"""Standard interfaces beside the custom ones (issue 12, items 2 and 4): each sim robot's
JointState and WrenchStamped equal its RobotState of the same stamp; the URDF is the MJCF's
(regenerated and compared, limits and kinematics checked against MuJoCo); /diagnostics from the
sims and the controller, with levels that follow what happens (a stall, NaN and clamped inputs,
an e-stop)."""
from pathlib import Path
import re
import xml.etree.ElementTree as ET

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
import mujoco
import numpy as np
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_msgs.srv import SetMode
from mo2mo_ros.robots.robot_model import default_model_path
from mo2mo_ros.robots.urdf import TOOL_FRAME, generate_urdf, quat_to_rpy
from mo2mo_ros.nodes.motion_copy_system import compose
from mo2mo_ros.nodes.sim_robot import SimRobotNode
from mo2mo_ros.testing import GraphWatch, wait_until

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / 'urdf' / 'brush_robot.urdf'
HOME = [0.1, 0.1, 0.02]
ACTUATOR_LIMIT = 60.0   # brush_robot.xml ctrlrange
NUMBER = re.compile(r'-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?|-?inf|nan')


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


# --- URDF ------------------------------------------------------------------------------------
def test_checked_in_urdf_is_what_generate_urdf_makes_of_the_mjcf():
    """Same text; numbers to 1e-12 relative (an ulp of MuJoCo's inertia arithmetic may differ
    by platform). Fix: generate_urdf --output urdf/brush_robot.urdf"""
    generated, shipped = generate_urdf(), URDF.read_text()
    assert NUMBER.split(generated) == NUMBER.split(shipped), 'urdf/brush_robot.urdf is stale'
    a, b = NUMBER.findall(generated), NUMBER.findall(shipped)
    assert len(a) == len(b)
    np.testing.assert_allclose([float(v) for v in a], [float(v) for v in b], rtol=1e-12)


def origin_matrix(element):
    """4x4 transform of a URDF <origin> (fixed-axis roll, pitch, yaw)."""
    origin = element.find('origin')
    xyz = np.array(origin.get('xyz', '0 0 0').split(), float)
    roll, pitch, yaw = np.array(origin.get('rpy', '0 0 0').split(), float)
    rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    ry = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]])
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rz @ ry @ rx, xyz
    return t


def urdf_frame(joints, link, q):
    """World transform of a link: the URDF's joint chain at joint values q (by joint name)."""
    by_child = {j.find('child').get('link'): j for j in joints}
    t = np.eye(4)
    while link in by_child:
        joint = by_child[link]
        step = origin_matrix(joint)
        if joint.get('type') == 'prismatic':
            slide = np.eye(4)
            slide[:3, 3] = np.array(joint.find('axis').get('xyz').split(), float) * q[joint.get('name')]
            step = step @ slide
        t = step @ t
        link = joint.find('parent').get('link')
    assert link == 'base_link'
    return t


def test_urdf_joints_limits_and_kinematics_match_the_mjcf():
    robot = ET.parse(URDF).getroot()
    joints = robot.findall('joint')
    links = {link.get('name') for link in robot.findall('link')}
    assert {j.find('child').get('link') for j in joints} | {'base_link'} == links   # one tree
    moving = {j.get('name'): j for j in joints if j.get('type') != 'fixed'}
    # the MJCF as written (xml), not as this project compiles it
    mjcf = ET.parse(default_model_path()).getroot()
    written = {j.get('name'): j for j in mjcf.iter('joint') if j.get('name')}
    assert list(moving) == list(written) == ['x', 'y', 'z']
    motors = {m.get('joint'): m for m in mjcf.iter('motor')}
    for name, joint in moving.items():
        assert joint.get('type') == 'prismatic'
        np.testing.assert_array_equal(np.array(joint.find('axis').get('xyz').split(), float),
                                      np.array(written[name].get('axis').split(), float))
        limit = joint.find('limit')
        assert [float(limit.get('lower')), float(limit.get('upper'))] == \
            [float(v) for v in written[name].get('range').split()]
        assert float(limit.get('effort')) == max(abs(float(v)) for v in
                                                 motors[name].get('ctrlrange').split())
        assert float(limit.get('effort')) == ACTUATOR_LIMIT
        assert float(limit.get('velocity')) > 0
        dynamics = joint.find('dynamics')
        assert float(dynamics.get('damping')) == float(written[name].get('damping'))
        assert float(dynamics.get('friction')) == float(written[name].get('frictionloss'))
    # forward kinematics: the URDF's tip and carriages are where MuJoCo puts them
    model = mujoco.MjModel.from_xml_path(default_model_path())
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        values = dict(zip(('x', 'y', 'z'), q))
        tip = urdf_frame(joints, TOOL_FRAME, values)
        np.testing.assert_allclose(tip[:3, 3], data.site(TOOL_FRAME).xpos, atol=1e-12)
        np.testing.assert_allclose(tip[:3, :3], data.site(TOOL_FRAME).xmat.reshape(3, 3), atol=1e-12)
        np.testing.assert_allclose(tip[:3, 3], q, atol=1e-12)   # a Cartesian gantry: q is the tip
        for body in ('x_carriage', 'y_carriage', 'z_carriage'):
            np.testing.assert_allclose(urdf_frame(joints, body, values)[:3, 3], data.body(body).xpos,
                                       atol=1e-12)
    # the masses are MuJoCo's
    for link in robot.findall('link'):
        if link.find('inertial') is not None:
            mass = float(link.find('inertial/mass').get('value'))
            assert mass == model.body(link.get('name')).mass[0]


def test_rpy_of_a_mujoco_quaternion_is_the_same_rotation_in_urdf_convention():
    """(the brush robot has no rotated body: checked here so a rotated one is written right)"""
    rng = np.random.default_rng(5)
    for _ in range(50):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        matrix = np.zeros(9)
        mujoco.mju_quat2Mat(matrix, quat)
        origin = ET.fromstring(f'<j><origin xyz="0 0 0" rpy="{" ".join(map(repr, quat_to_rpy(quat)))}"/></j>')
        np.testing.assert_allclose(origin_matrix(origin)[:3, :3], matrix.reshape(3, 3), atol=1e-12)


# --- JointState and WrenchStamped ------------------------------------------------------------
def test_joint_state_and_wrench_equal_the_robot_state_of_the_same_stamp(ros):
    robot = ros.add(SimRobotNode, namespace='follower', parameter_overrides=[
        Parameter(k, value=v) for k, v in dict(role='follower', home=HOME, publish_clock=False).items()])
    probe = ros.node('standard_probe')
    received = {'state': {}, 'joint_states': {}, 'external_wrench': {}}
    for topic, kind in (('state', RobotState), ('joint_states', JointState),
                        ('external_wrench', WrenchStamped)):
        probe.create_subscription(kind, f'/follower/{topic}',
                                  lambda m, got=received[topic]: got.setdefault(stamp_ns(m), m), 1000)
    every_joint_state = []
    probe.create_subscription(JointState, '/follower/joint_states', every_joint_state.append, 1000)
    command = ros.publisher(probe, RobotCommand, '/follower/command')
    # the sim sends the standard messages only to subscribers: wait until it has matched ours
    wait_until(lambda: robot.joint_state_pub.get_subscription_count() >= 1
               and robot.wrench_pub.get_subscription_count() >= 1, 10, what='the probe to match')
    n, sent = 120, {}
    for k in range(n):
        msg = RobotCommand()
        msg.header.stamp.nanosec = k * 1_000_000
        # moves every axis, lands on the paper (a contact force), then one beyond the actuators
        msg.force = [3.0 * np.sin(0.05 * k), -2.0, -4.0 if k < 100 else 0.0]
        if k == 110:
            msg.force = [500.0, -2.0, 0.0]
        command.publish(msg)
        sent[(k + 1) * 1_000_000] = np.clip(msg.force, -ACTUATOR_LIMIT, ACTUATOR_LIMIT)
        wait_until(lambda: all((k + 1) * 1_000_000 in got for got in received.values()), 10,
                   what=f'period {k + 1} on all three topics')
    for stamp, effort in sent.items():
        state = received['state'][stamp]
        joints, wrench = received['joint_states'][stamp], received['external_wrench'][stamp]
        assert joints.name == ['x', 'y', 'z']
        np.testing.assert_array_equal(joints.position, state.position)
        np.testing.assert_array_equal(joints.velocity, state.velocity)
        np.testing.assert_array_equal(joints.effort, effort)   # the force applied up to the stamp
        f, torque = wrench.wrench.force, wrench.wrench.torque
        np.testing.assert_array_equal([f.x, f.y, f.z], state.external_force)
        assert [torque.x, torque.y, torque.z] == [0.0, 0.0, 0.0]
        assert wrench.header.frame_id == f'follower/{TOOL_FRAME}'
    assert received['joint_states'][111 * 1_000_000].effort[0] == ACTUATOR_LIMIT   # clamped
    forces = np.array([received['state'][s].external_force for s in sent])
    assert forces[:, 2].max() > 1.0                     # it pressed on the paper: a real force
    # the state is re-announced while the loop waits, the JointState is not (tf2 refuses a
    # repeated stamp) ...
    last = n * 1_000_000
    states = []
    probe.create_subscription(RobotState, '/follower/state', states.append, 100)
    wait_until(lambda: len(states) >= 3, 10, what='re-announced states')
    assert {stamp_ns(m) for m in states} == {last}
    assert [stamp_ns(m) for m in every_joint_state].count(last) == 1
    # ... except after ~/reset: the same stamp, the home pose
    assert ros.call(probe.create_client(Trigger, '/follower/sim_robot/reset'), Trigger.Request()).success
    wait_until(lambda: [stamp_ns(m) for m in every_joint_state].count(last) == 2, 10,
               what='the JointState of the reset')
    np.testing.assert_allclose(every_joint_state[-1].position, HOME, atol=2e-6)   # encoder noise


def test_leader_wrench_is_the_hand_force_in_its_namespaced_tool_frame(ros):
    """A leader of a second pair (namespace /pair2/leader): the tool frame follows the namespace
    (robot_state_publisher's frame_prefix pair2/leader/), the wrench is the operator's hand."""
    robot = ros.add(SimRobotNode, namespace='/pair2/leader', parameter_overrides=[
        Parameter(k, value=v) for k, v in dict(role='leader', home=HOME, ideal_sensors=True).items()])
    probe = ros.node('wrench_probe')
    wrenches = {}
    probe.create_subscription(WrenchStamped, '/pair2/leader/external_wrench',
                              lambda m: wrenches.setdefault(stamp_ns(m), m), 100)
    command = ros.publisher(probe, RobotCommand, '/pair2/leader/command')
    hand = ros.publisher(probe, WrenchStamped, '/pair2/leader/hand_wrench')
    wait_until(lambda: robot.wrench_pub.get_subscription_count() >= 1, 10, what='the probe to match')
    for k, push in enumerate(([1.5, -0.5, 0.25], [0.0, 2.0, -1.0])):
        c = RobotCommand()
        c.header.stamp.nanosec = k * 1_000_000
        c.force = [0.0, 0.0, 0.3 * 9.81]
        w = WrenchStamped()
        w.header.stamp.nanosec = k * 1_000_000
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = push
        command.publish(c)
        hand.publish(w)
        wait_until(lambda: (k + 1) * 1_000_000 in wrenches, 10, what=f'period {k + 1}')
        got = wrenches[(k + 1) * 1_000_000]
        assert [got.wrench.force.x, got.wrench.force.y, got.wrench.force.z] == push
        assert got.header.frame_id == f'pair2/leader/{TOOL_FRAME}'


# --- diagnostics -----------------------------------------------------------------------------
class DiagnosticsLog:
    def __init__(self, node):
        self.statuses: list[DiagnosticStatus] = []
        node.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda m: self.statuses.extend(m.status), 100)

    def of(self, name):
        return [s for s in self.statuses if s.name == name]

    def wait(self, name, predicate, what, timeout=15.0, after=0):
        """The first status of name (after the first `after` of them) for which predicate holds."""
        found = []

        def seen():
            found[:] = [s for s in self.of(name)[after:] if predicate(s)]
            return bool(found)
        wait_until(seen, timeout, what=f'{name}: {what}')
        return found[0]


def values(status):
    return {kv.key: kv.value for kv in status.values}


def test_sim_diagnostics_rate_nan_and_clamped_inputs_and_a_stall(ros):
    robot = ros.add(SimRobotNode, namespace='follower', parameter_overrides=[
        Parameter(k, value=v) for k, v in dict(role='follower', home=HOME, publish_clock=False,
                                               stall_timeout=30.0).items()])
    probe = ros.node('diagnostics_probe')
    log = DiagnosticsLog(probe)
    name = 'follower/sim_robot: lockstep loop'
    command = probe.create_publisher(RobotCommand, '/follower/command', 100)
    states = {}
    probe.create_subscription(RobotState, '/follower/state',
                              lambda m: states.setdefault(stamp_ns(m), m), 1000)
    ros.wait_for_subscribers(probe, '/follower/command')
    first = log.wait(name, lambda s: True, 'a first status')
    assert first.level == DiagnosticStatus.OK and first.hardware_id == 'follower'
    assert 'to start' in first.message

    k = 0

    def periods(count, force=(0.0, 0.0, 0.3 * 9.81)):
        nonlocal k
        for _ in range(count):
            msg = RobotCommand()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
            msg.force = [float(v) for v in force]
            command.publish(msg)
            k += 1
            wait_until(lambda: k * 1_000_000 in states, 10, what=f'period {k}')

    # a running loop: OK, its rate
    seen = len(log.of(name))
    periods(300)
    running = log.wait(name, lambda s: float(values(s)['periods/s']) > 0, 'a loop rate', after=seen)
    assert running.level == DiagnosticStatus.OK, running.message
    # a NaN command: ERROR in the report that first counts it
    periods(1, (float('nan'), 0.0, 0.0))
    periods(5)
    error = log.wait(name, lambda s: values(s)['non-finite inputs'] == '1', 'the NaN counted')
    assert error.level == DiagnosticStatus.ERROR and 'non-finite' in error.message
    # a command beyond the actuators: WARN (saturation) in the report that first counts it
    periods(1, (500.0, 0.0, 0.0))
    periods(5)
    warn = log.wait(name, lambda s: values(s)['clamped inputs'] == '1', 'the clamp counted')
    assert warn.level == DiagnosticStatus.WARN and 'clamped' in warn.message
    assert values(warn)['non-finite inputs'] == '1'      # totals stay, the level does not
    # no more commands: stalled after stall_timeout (live: now short), WARN naming the input
    assert robot.set_parameters([Parameter('stall_timeout', value=0.3)])[0].successful
    stall = log.wait(name, lambda s: 'lockstep stalled' in s.message, 'the stall')
    assert stall.level == DiagnosticStatus.WARN and '/follower/command' in stall.message
    # one command and it runs again: OK
    assert robot.set_parameters([Parameter('stall_timeout', value=30.0)])[0].successful
    seen = len(log.of(name))
    periods(1)
    again = log.wait(name, lambda s: float(values(s)['sim time [s]']) >= (k - 0.5) * 1e-3,
                     'a status of the resumed loop', after=seen)
    assert again.level == DiagnosticStatus.OK and again.message == 'OK', again.message


def test_controller_and_sim_diagnostics_in_the_composed_graph_and_an_estop_warning(ros):
    ros.add_nodes(compose(ros.context, overrides={'leader': {'home': HOME},
                                                  'follower': {'home': HOME}}))
    probe = ros.node('graph_diagnostics_probe')
    log = DiagnosticsLog(probe)
    GraphWatch(probe).wait_ready(60)
    controller = 'bilateral_controller: control loop'
    ok = log.wait(controller, lambda s: values(s)['ready'] == 'True'
                  and float(values(s)['periods/s']) > 0, 'ready and running')
    assert ok.level == DiagnosticStatus.OK, ok.message
    assert values(ok)['mode'] == 'bilateral'
    assert ok.hardware_id == 'leader, follower'          # the robots it drives
    for robot in ('leader', 'follower'):
        sim = log.wait(f'{robot}/sim_robot: lockstep loop',
                       lambda s: float(values(s)['periods/s']) > 0, 'running')
        assert sim.level == DiagnosticStatus.OK, sim.message
    assert ros.call(probe.create_client(Trigger, '/bilateral_controller/estop'), Trigger.Request()).success
    stopped = log.wait(controller, lambda s: 'e-stop' in s.message, 'the e-stop')
    assert stopped.level == DiagnosticStatus.WARN and values(stopped)['mode'] == 'idle'
    assert ros.call(probe.create_client(Trigger, '/bilateral_controller/resume'),
                    Trigger.Request()).success            # the e-stop latched: resume first
    answer = ros.call(probe.create_client(SetMode, '/bilateral_controller/set_mode'),
                      SetMode.Request(mode='bilateral'))
    assert answer.success
    seen = len(log.of(controller))
    resumed = log.wait(controller, lambda s: values(s)['mode'] == 'bilateral', 'bilateral again',
                       after=seen)
    assert resumed.level == DiagnosticStatus.OK, resumed.message
