"""The recorder's /diagnostics (issue 12, item 4) from a real recorder over DDS: idle OK, counts
that rise while recording, WARN below disk_warn_mb (set live above the real free space), ERROR
from a full disk (ENOSPC from /dev/full) through the stop and from a start that cannot make its
bag, and OK again from the next start that succeeds."""
import os
import shutil
import socket
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
import pytest
from rclpy.parameter import Parameter

from mo2mo_msgs.msg import RobotState
from mo2mo_msgs.srv import StartRecording, StopRecording
from mo2mo_ros.testing import wait_until
from test_recorder import recorder, start, state, stop, typestore  # noqa: F401 (fixture)
from test_standard_interfaces import DiagnosticsLog, values

NAME = 'recorder: recording'
N = 100


@pytest.mark.skipif(not os.path.exists('/dev/full'), reason='needs /dev/full')
def test_recorder_diagnostics_idle_recording_low_disk_and_a_write_error(ros, tmp_path):
    node = recorder(ros, tmp_path, topics=['/leader/state', '/leader/hand_wrench'],
                    disk_warn_mb=1)
    probe = ros.node('recorder_diagnostics_probe')
    log = DiagnosticsLog(probe)
    states = probe.create_publisher(RobotState, '/leader/state', 1000)
    wait_until(lambda: '/leader/state' in dict(node.get_topic_names_and_types()),
               what='the publisher in the recorder graph')

    idle = log.wait(NAME, lambda s: True, 'a first status')
    assert idle.level == DiagnosticStatus.OK and idle.message == 'idle', idle.message
    assert idle.hardware_id == socket.gethostname()       # the machine whose disk it writes
    assert values(idle)['state'] == 'idle' and values(idle)['messages written'] == '0'
    free_mb = shutil.disk_usage(tmp_path).free / 1e6
    assert abs(float(values(idle)['free disk [MB]']) - free_mb) < max(100.0, 0.05 * free_mb)

    # recording: the counts rise, with a write rate
    assert start(ros, probe, 'good').success
    ros.wait_for_subscribers(probe, '/leader/state')
    written = []
    for batch in (1, 2):
        for i in range((batch - 1) * N, batch * N):
            states.publish(state(i))
        status = log.wait(NAME, lambda s: values(s)['messages written'] == str(batch * N),
                          f'{batch * N} messages written')
        assert status.level == DiagnosticStatus.OK, status.message
        assert status.message.startswith('recording good')
        v = values(status)
        assert v['state'] == 'recording' and v['bag'] == 'good' and v['topics recorded'] == '1'
        assert v['messages received'] == str(batch * N) and v['messages dropped'] == '0'
        written.append(float(v['write rate [msg/s]']))
    assert all(rate > 0 for rate in written), written   # the first status that counts a batch

    # less free space than disk_warn_mb (live): WARN, and OK again once it is lowered
    high = int(free_mb * 2) + 1
    assert node.set_parameters([Parameter('disk_warn_mb', value=high)])[0].successful
    low = log.wait(NAME, lambda s: s.level == DiagnosticStatus.WARN, 'the low disk warning')
    assert 'low disk space' in low.message and f'disk_warn_mb {high}' in low.message
    assert node.set_parameters([Parameter('disk_warn_mb', value=1)])[0].successful
    seen = len(log.of(NAME))
    log.wait(NAME, lambda s: s.level == DiagnosticStatus.OK, 'OK again', after=seen)
    assert stop(ros, probe).success
    done = log.wait(NAME, lambda s: values(s)['state'] == 'idle' and values(s)['bag'] == 'good',
                    'idle after the good bag')
    assert done.level == DiagnosticStatus.OK and done.message == 'idle', done.message
    assert values(done)['messages written'] == str(2 * N)

    # a full disk: ERROR while recording, and after the stop until the next start
    assert start(ros, probe, 'full').success
    ros.wait_for_subscribers(probe, '/leader/state')
    planted = tmp_path / 'full' / 'metadata.yaml.tmp'

    def plant():   # ENOSPC from the kernel; the recorder may be writing its own .tmp just now
        try:
            planted.symlink_to('/dev/full')
        except FileExistsError:
            return False
        return True
    wait_until(plant, 60, what='metadata.yaml.tmp free (the recorder between two writes)')
    probe.create_publisher(WrenchStamped, '/leader/hand_wrench', 10)  # a topic: metadata.yaml
    failed = log.wait(NAME, lambda s: s.level == DiagnosticStatus.ERROR, 'the write error')
    assert values(failed)['bag'] == 'full' and values(failed)['state'] == 'recording'
    assert 'No space left on device' in failed.message and 'bag_recover' in failed.message
    assert not stop(ros, probe).success
    after = log.wait(NAME, lambda s: values(s)['state'] == 'idle' and values(s)['bag'] == 'full',
                     'idle after the full bag')
    assert after.level == DiagnosticStatus.ERROR and 'No space left' in after.message

    # a start that cannot make its bag (output_dir under a file): ERROR too
    (tmp_path / 'a_file').write_text('')
    assert node.set_parameters([Parameter('output_dir', value=str(tmp_path / 'a_file' / 'x'))]
                               )[0].successful
    assert not start(ros, probe, 'nowhere').success
    refused = log.wait(NAME, lambda s: '~/start could not write' in s.message, 'the failed start')
    assert refused.level == DiagnosticStatus.ERROR and 'a_file' in refused.message
    assert node.set_parameters([Parameter('output_dir', value=str(tmp_path))])[0].successful

    # the next good recording: OK from its start
    assert start(ros, probe, 'next').success
    ros.wait_for_subscribers(probe, '/leader/state')
    for i in range(N):
        states.publish(state(i))
    again = log.wait(NAME, lambda s: values(s)['bag'] == 'next', 'a status of the next bag')
    assert again.level == DiagnosticStatus.OK, again.message
    log.wait(NAME, lambda s: values(s)['messages written'] == str(N) and values(s)['bag'] == 'next',
             'the next bag written')
    assert stop(ros, probe).success
    last = log.wait(NAME, lambda s: values(s)['state'] == 'idle' and values(s)['bag'] == 'next',
                    'idle after the next bag')
    assert last.level == DiagnosticStatus.OK and last.message == 'idle', last.message


def test_relative_topics_are_the_recorders_namespace(ros, tmp_path, typestore):  # noqa: F811
    """The shipped topics are relative: a recorder started in a robot pair's namespace records
    that pair's topics (/pair2/leader/state) and not the root pair's (/leader/state, published
    alongside), /clock and /tf stay global; the bag, read by rosbags, holds exactly that."""
    import yaml
    from rosbags.rosbag2 import Reader
    from rosgraph_msgs.msg import Clock
    from tf2_msgs.msg import TFMessage
    from mo2mo_ros.nodes.recorder import DEFAULT_TOPICS, RecorderNode
    from test_recorder import clock
    shipped = yaml.safe_load((Path(__file__).resolve().parents[1] / 'config' / 'recorder.yaml')
                             .read_text())['/**/recorder']['ros__parameters']['topics']
    assert shipped == DEFAULT_TOPICS and 'leader/state' in shipped
    node = ros.add(RecorderNode, cli_args=['--ros-args', '-r', '__ns:=/pair2'],
                   parameter_overrides=[Parameter('output_dir', value=str(tmp_path)),
                                        Parameter('graph_scan_period', value=0.1),
                                        Parameter('flush_period', value=0.2)])
    assert '/pair2/leader/state' in node.topics and '/pair2/motion/leader' in node.topics
    assert '/clock' in node.topics and not any(t.startswith('/leader') for t in node.topics)

    probe = ros.node('namespaced_recorder_probe')
    publishers = {topic: probe.create_publisher(kind, topic, 1000) for topic, kind in (
        ('/pair2/leader/state', RobotState), ('/pair2/motion/leader', RobotState),
        ('/leader/state', RobotState), ('/motion/leader', RobotState), ('/clock', Clock),
        ('/tf', TFMessage))}
    wait_until(lambda: set(publishers) <= set(dict(node.get_topic_names_and_types())),
               what='the publishers in the recorder graph')
    request = StartRecording.Request(bag_name='pair2', trial=-1)
    response = ros.call(probe.create_client(StartRecording, '/pair2/recorder/start'), request)
    assert response.success, response.message
    recorded = ('/pair2/leader/state', '/pair2/motion/leader', '/clock', '/tf')
    for topic in recorded:
        ros.wait_for_subscribers(probe, topic)
    for topic in ('/leader/state', '/motion/leader'):    # the root pair's: nobody records them
        assert probe.get_subscriptions_info_by_topic(topic) == [], topic
    for i in range(N):
        for topic, publisher in publishers.items():
            publisher.publish(clock(i) if topic == '/clock' else TFMessage() if topic == '/tf'
                              else state(i))
    wait_until(lambda: sum(node._recording.received.values()) >= len(recorded) * N,
               what='the recorder to receive every message of its pair')
    response = ros.call(probe.create_client(StopRecording, '/pair2/recorder/stop'),
                        StopRecording.Request())
    assert response.success, response.message
    with Reader(tmp_path / 'pair2') as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        stamps = [typestore.deserialize_cdr(raw, c.msgtype).header.stamp.nanosec
                  for c, _, raw in reader.messages() if c.topic == '/pair2/leader/state']
    assert counts == {topic: N for topic in recorded}, counts
    assert stamps == [state(i).header.stamp.nanosec for i in range(N)]
