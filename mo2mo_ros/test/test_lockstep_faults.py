"""The lockstep loop under faults: lost, duplicated and late messages on every control topic
cost re-announcements, never a deadlock, and never change what is recorded."""
from collections import Counter
import os

from geometry_msgs.msg import WrenchStamped
import numpy as np
from rclpy.action import ActionClient
from std_srvs.srv import SetBool

from mo2mo_msgs.action import WriteCharacter
from mo2mo_msgs.msg import RobotCommand, RobotState
from mo2mo_ros.nodes.motion_copy_system import compose
from mo2mo_ros.testing import GraphWatch, NodeHarness, wait_until
from mo2mo_ros.testing.lossy_relay import FAULTS, LossyRelay

# each of drop, duplicate and delay hits this fraction of the messages of every control topic
FAULT_FRACTION = float(os.environ.get('MO2MO_FAULT_FRACTION', '0.05'))
RECORDED = ('/leader/state', '/follower/state', '/motion/leader', '/motion/follower')
GOAL = WriteCharacter.Goal(character='ju', skill='non-expert', seed=7)


def lossy_links():
    """Every control link through the relay: (source, type, relayed topic, consumer, remap)."""
    return [
        ('/leader/state', RobotState, '/lossy/controller/leader/state', 'controller'),
        ('/follower/state', RobotState, '/lossy/controller/follower/state', 'controller'),
        ('/leader/state', RobotState, '/lossy/operator/leader/state', 'operator'),
        ('/leader/command', RobotCommand, '/lossy/leader/command', 'leader'),
        ('/follower/command', RobotCommand, '/lossy/follower/command', 'follower'),
        ('/leader/hand_wrench', WrenchStamped, '/lossy/leader/hand_wrench', 'leader'),
    ]


def write_once(fraction: float, seed: int = 1):
    """Write GOAL from stamp 0 on a fresh graph; every recorded topic's samples by stamp."""
    with NodeHarness() as ros:
        overrides = {name: {'start_paused': True, 'republish_period': 0.005}
                     for name in ('leader', 'follower')}
        remaps, relays = {}, []
        if fraction > 0:
            for i, (source, msg_type, relayed, consumer) in enumerate(lossy_links()):
                remaps.setdefault(consumer, []).extend(['-r', f'{source}:={relayed}'])
                relays.append(ros.add(LossyRelay, routes={source: (msg_type, relayed)},
                                      fraction=fraction, seed=seed + i, node_name=f'relay_{i}'))
        nodes = dict(zip(('leader', 'follower', 'controller', 'operator'),
                         compose(ros.context, overrides=overrides, ros_args=remaps)))
        ros.add_nodes(list(nodes.values()))
        probe = ros.node('fault_probe')
        watch = GraphWatch(probe)
        samples = {topic: {} for topic in RECORDED}
        changed = []   # (topic, stamp) heard twice with other values: asserted below, not here

        def keep(topic, msg):   # (an assert in a callback would stop the executor, and the test)
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            row = np.concatenate([msg.position, msg.velocity, msg.external_force])
            if stamp in samples[topic] and not np.array_equal(samples[topic][stamp], row):
                changed.append((topic, stamp))   # a re-announced state repeats its sample exactly
            samples[topic][stamp] = row
        for topic in RECORDED:
            probe.create_subscription(RobotState, topic, lambda m, t=topic: keep(t, m), 10000)

        # paused at stamp 0: the write starts at the same period in every run
        # discovery of the composed nodes and relays: seconds idle, far more on a busy machine
        wait_until(lambda: nodes['operator'].answered_stamp == 0, 120, what='stamp 0 answered')
        client = ActionClient(probe, WriteCharacter, '/operator/write')
        assert client.wait_for_server(timeout_sec=30)
        handle = watch.send_goal(client, GOAL, 30)
        assert handle.accepted
        wait_until(lambda: nodes['operator'].plan is not None, 30, what='the plan')
        for topic in RECORDED:   # the probe hears every period from 1 ms on (stamp 0 may precede it)
            ros.wait_for_publishers(probe, topic)
        for role in ('leader', 'follower'):
            pause = probe.create_client(SetBool, f'/{role}/sim_robot/pause')
            assert ros.call(pause, SetBool.Request(data=False)).success
        # 8.1 s of writing: the timeout counts the loop's own time (GraphWatch.wait), so a loaded
        # machine that runs the loop slowly gets the wall time it needs
        result = watch.wait(handle.get_result_async(), 60, 'write result').result
        assert result.success, result.message
        assert not changed, f'samples that changed when heard again: {changed[:5]}'
        faults = sum((relay.total() for relay in relays), Counter())
        return ({t: dict(s) for t, s in samples.items()}, faults, nodes['controller'].periods_answered)


def test_faults_on_every_control_topic_change_nothing_recorded():
    clean, _, _ = write_once(0.0)
    lossy, faults, answered = write_once(FAULT_FRACTION)
    print('faults', dict(faults), 'periods', answered)
    for fault in FAULTS:
        assert faults[fault] >= 0.5 * FAULT_FRACTION * faults['received'], (fault, faults)
    for topic in RECORDED:
        # from the first period of writing (stamp 1 ms) to the end of the shorter run
        clean_stamps = [k for k in sorted(clean[topic]) if k > 0]
        lossy_stamps = [k for k in sorted(lossy[topic]) if k > 0]
        common = sorted(set(clean_stamps) & set(lossy_stamps))
        assert len(common) > 3000, (topic, len(common))
        assert common[0] == 1_000_000, (topic, common[0])
        assert common == clean_stamps[:len(common)] == lossy_stamps[:len(common)], topic
        a = np.array([clean[topic][k] for k in common])
        b = np.array([lossy[topic][k] for k in common])
        assert np.array_equal(a, b), (topic, np.abs(a - b).max())
