"""TF and the robot description (issue 20, item 3): a real sim_robot over DDS sends
robot_description (latched: a late subscriber gets the installed URDF), /tf_static (world ->
<ns>/base_link where it stands, the URDF's fixed joints) and /tf (the moving joints, stamped with
the state's stamps); the chain world -> <ns>/tip is where the state says the tip is; the real
recorder writes them to an MCAP bag that rosbags reads back."""
from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_msgs.srv import StartRecording, StopRecording
from mo2mo_ros.robots.frames import robot_frames
from mo2mo_ros.core.paths import urdf_path
from mo2mo_ros.robots.urdf import prefixed
from mo2mo_ros.nodes.common import LATCHED_QOS
from mo2mo_ros.nodes.params import ParameterError
from mo2mo_ros.nodes.recorder import RecorderNode
from mo2mo_ros.nodes.robot_loop import compose_loop
from mo2mo_ros.nodes.sim_robot import SimRobotNode
from mo2mo_ros.testing import GraphWatch, wait_until

NS = 'tftest/follower'              # a namespace of its own: frames tftest/follower/...
BASE = [0.5, -0.25, 0.125]          # where this robot stands in the world
DIVISOR = 5
PERIOD_NS = 1_000_000


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def matrix(transform):
    """4x4 of a geometry_msgs Transform (rclpy's or rosbags')."""
    t, q = transform.translation, transform.rotation
    x, y, z, w = q.x, q.y, q.z, q.w
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = [t.x, t.y, t.z]
    return m


def chain(transforms, target, root='world'):
    """World transform of target: the product of the parent -> child transforms up to root."""
    by_child = {t.child_frame_id: t for t in transforms}
    m, frame, links = np.eye(4), target, []
    while frame != root:
        assert frame in by_child, f'no transform to {frame} (have {sorted(by_child)})'
        step = by_child[frame]
        m = matrix(step.transform) @ m
        links.append(frame)
        frame = step.header.frame_id
    return m, links[::-1]


def sim(ros, **params):
    values = dict(role='follower', home=[0.1, 0.1, 0.02], publish_clock=False,
                  base_position=BASE, tf_divisor=DIVISOR)
    values.update(params)
    return ros.add(SimRobotNode, namespace='/' + NS, parameter_overrides=[
        Parameter(k, value=v) for k, v in values.items()])


def drive(ros, probe, states, periods):
    """Lockstep: a command per period, each once the state it answers has arrived."""
    command = ros.publisher(probe, RobotCommand, f'/{NS}/command')
    for k in range(periods):
        wait_until(lambda: k * PERIOD_NS in states, 10, what=f'the state of period {k}')
        msg = RobotCommand()
        msg.header.stamp.nanosec = k * PERIOD_NS
        msg.force = [4.0 * np.sin(0.1 * k), -3.0, 2.0]   # every axis moves
        command.publish(msg)
    wait_until(lambda: periods * PERIOD_NS in states, 10, what=f'the state of period {periods}')


def test_tf_chain_is_the_state_and_the_description_is_latched(ros):
    robot = sim(ros)
    probe = ros.node('tf_probe')
    states, tf = {}, []
    probe.create_subscription(RobotState, f'/{NS}/state',
                              lambda m: states.setdefault(stamp_ns(m.header), m), 1000)
    probe.create_subscription(TFMessage, '/tf', tf.append, 1000)
    wait_until(lambda: robot.tf_pub.get_subscription_count() >= 1, 10, what='/tf to match the probe')
    periods = 60
    drive(ros, probe, states, periods)
    last = (periods // DIVISOR) * DIVISOR * PERIOD_NS
    wait_until(lambda: any(stamp_ns(t.header) == last for m in tf for t in m.transforms), 10,
               what='the /tf of the last period')
    # subscribers that come late: the latched description and fixed frames reach them
    descriptions, statics = [], []
    late = ros.node('late_probe')
    late.create_subscription(String, f'/{NS}/robot_description', descriptions.append, LATCHED_QOS)
    late.create_subscription(TFMessage, '/tf_static', statics.append, LATCHED_QOS)
    wait_until(lambda: descriptions and statics, 10, what='the latched robot_description and /tf_static')
    assert descriptions[0].data == prefixed(urdf_path().read_text(), NS + '/')
    fixed = [t for m in statics for t in m.transforms]
    assert {(t.header.frame_id, t.child_frame_id) for t in fixed} == {
        ('world', f'{NS}/base_link'), (f'{NS}/z_carriage', f'{NS}/tip')}
    # the description's links are the TF frames (description_prefixed): a viewer matches them
    robot = ET.fromstring(descriptions[0].data)
    links = {link.get('name') for link in robot.findall('link')}
    frames = {t.child_frame_id for m in [*statics, *tf] for t in m.transforms
              if t.child_frame_id.startswith(NS + '/')}
    assert links == frames == {f'{NS}/{name}' for name in
                               ('base_link', 'x_carriage', 'y_carriage', 'z_carriage', 'tip')}
    assert {j.find('child').get('link') for j in robot.findall('joint')} == links - {f'{NS}/base_link'}

    ours = [m for m in tf if m.transforms[0].child_frame_id.startswith(NS + '/')]
    stamps = [stamp_ns(m.transforms[0].header) for m in ours]
    # every DIVISOR-th state, once each, in order (that of period 0 went out when the node
    # started, to no subscriber: /tf is sent only while it has one, and is not latched)
    assert stamps == list(range(DIVISOR * PERIOD_NS, last + 1, DIVISOR * PERIOD_NS))
    moved = []
    for msg, stamp in zip(ours, stamps):
        assert {stamp_ns(t.header) for t in msg.transforms} == {stamp}
        tip, links = chain(fixed + list(msg.transforms), f'{NS}/tip')
        assert links == [f'{NS}/{name}' for name in
                         ('base_link', 'x_carriage', 'y_carriage', 'z_carriage', 'tip')]
        position = np.array(states[stamp].position)
        np.testing.assert_allclose(tip[:3, 3], np.add(BASE, position), atol=1e-12)
        np.testing.assert_allclose(tip[:3, :3], np.eye(3), atol=1e-12)
        moved.append(position)
    assert np.ptp(np.array(moved), axis=0).min() > 1e-4   # each joint moved: a real test of each


def test_a_recorded_bag_holds_tf_stamped_as_the_states_and_the_description(ros, tmp_path):
    robot = sim(ros, tf_divisor=2, description_prefixed=False)
    recorder = ros.add(RecorderNode, parameter_overrides=[Parameter(k, value=v) for k, v in dict(
        output_dir=str(tmp_path), graph_scan_period=0.1, flush_period=0.2,
        topics=[f'{NS}/state', '/tf', '/tf_static', f'{NS}/robot_description']).items()])
    probe = ros.node('bag_probe')
    states = {}
    probe.create_subscription(RobotState, f'/{NS}/state',
                              lambda m: states.setdefault(stamp_ns(m.header), m), 1000)
    topics = {f'/{NS}/state', '/tf', '/tf_static', f'/{NS}/robot_description'}
    wait_until(lambda: topics <= set(dict(recorder.get_topic_names_and_types())), 10,
               what='the topics in the recorder graph')
    started = ros.call(probe.create_client(StartRecording, '/recorder/start'),
                       StartRecording.Request(bag_name='tf_bag', trial=-1))
    assert started.success, started.message
    wait_until(lambda: robot.tf_pub.get_subscription_count() >= 1, 10, what='/tf to match the recorder')
    periods = 40
    drive(ros, probe, states, periods)
    wait_until(lambda: recorder._recording.received.get(f'/{NS}/state', 0) >= periods + 1
               and recorder._recording.received.get('/tf', 0) >= periods // 2, 10,
               what='the recorder to receive every state and /tf')
    stopped = ros.call(probe.create_client(StopRecording, '/recorder/stop'), StopRecording.Request())
    assert stopped.success, stopped.message

    got = {}
    with AnyReader([Path(stopped.bag_path)]) as reader:   # types from the bag's own definitions
        for connection, _, raw in reader.messages():
            got.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
        types = {c.topic: c.msgtype for c in reader.connections}
    assert types['/tf'] == types['/tf_static'] == 'tf2_msgs/msg/TFMessage'
    assert types[f'/{NS}/robot_description'] == 'std_msgs/msg/String'
    # published before the recording began: in the bag all the same (latched); the file as
    # installed (description_prefixed false: robot_state_publisher's frame_prefix convention)
    assert [m.data for m in got[f'/{NS}/robot_description']] == [urdf_path().read_text()]
    fixed = [t for m in got['/tf_static'] for t in m.transforms]
    placement = [t for t in fixed if t.child_frame_id == f'{NS}/base_link']
    assert [t.header.frame_id for t in placement] == ['world']
    recorded_states = {stamp_ns(m.header): m for m in got[f'/{NS}/state']}
    tf_stamps = [stamp_ns(m.transforms[0].header) for m in got['/tf']]
    # every second state, but that of period 0 (sent when the node started, before /tf had a
    # subscriber; the recorder has its state from a re-announcement)
    expected = [s for s in sorted(recorded_states) if (s // PERIOD_NS) % 2 == 0 and s > 0]
    assert tf_stamps == expected and len(expected) >= periods // 2
    for msg, stamp in zip(got['/tf'], tf_stamps):
        tip, _ = chain(fixed + list(msg.transforms), f'{NS}/tip')
        np.testing.assert_allclose(tip[:3, 3], np.add(BASE, recorded_states[stamp].position),
                                   atol=1e-12)


@pytest.mark.parametrize('name, value, says', [
    ('base_position', [0.0, 0.0, 100.0], 'z = 100.0'),
    ('base_position', [0.0, 0.0], '2 element(s)'),
    ('world_frame', '/world', 'not allowed'),      # tf2 frame ids have no leading '/'
    ('tf_divisor', 0, 'tf_divisor'),
])
def test_placement_and_tf_parameters_are_checked(ros, name, value, says):
    with pytest.raises(ParameterError) as refused:
        sim(ros, **{name: value})
    assert name in str(refused.value) and says in str(refused.value), str(refused.value)


def test_the_composed_robot_loop_sends_the_same_tf(ros, request):
    """robot_loop owns both sims (driven): it sends their /tf with the states it publishes."""
    nodes = ros.add_nodes(compose_loop(ros.context, overrides={'robot_loop': {}}))
    sims = {node.role: node for node in nodes if isinstance(node, SimRobotNode)}
    probe = ros.node('loop_tf_probe')
    states, tf = {}, []
    for role in sims:
        probe.create_subscription(RobotState, f'/{role}/state', lambda m, role=role: states.setdefault(
            (role, stamp_ns(m.header)), m), 10000)
    probe.create_subscription(TFMessage, '/tf', tf.append, 10000)
    loop = nodes[-1].loop.start()
    request.addfinalizer(loop.stop)   # before the harness destroys the nodes
    GraphWatch(probe).wait_ready(60)
    divisor = sims['follower'].tf_divisor
    wait_until(lambda: sum(m.transforms[0].child_frame_id.startswith(r + '/') for m in tf
                           for r in sims) >= 20, 60, what='/tf of both robots from the loop')
    loop.stop()
    statics = {r: [t for f in robot_frames(s.robot.model)[0]
                   for t in [SimRobotNode._transform(f'{r}/{f.parent}', f'{r}/{f.child}', *f.at(0.0))]]
               for r, s in sims.items()}
    checked = set()
    for msg in list(tf):
        role = msg.transforms[0].child_frame_id.split('/')[0]
        stamp = stamp_ns(msg.transforms[0].header)
        assert (stamp // PERIOD_NS) % divisor == 0
        if (role, stamp) not in states:
            continue   # the loop outruns this probe: what it took must match, not all of it
        placement = SimRobotNode._transform('world', f'{role}/base_link',
                                            tuple(sims[role].base_position), (0.0, 0.0, 0.0, 1.0))
        tip, _ = chain([placement, *statics[role], *msg.transforms], f'{role}/tip')
        np.testing.assert_allclose(tip[:3, 3], np.add(sims[role].base_position,
                                                      states[role, stamp].position), atol=1e-12)
        checked.add(role)
    assert checked == {'leader', 'follower'}
    assert sims['leader'].base_position != sims['follower'].base_position   # not both at the origin
