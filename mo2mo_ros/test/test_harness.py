"""The launch-free harness itself: real DDS traffic between in-process nodes, clean shutdown."""
import os

from std_msgs.msg import String
from std_srvs.srv import Trigger

from mo2mo_ros.testing import NodeHarness, wait_until


def test_private_localhost_domain():
    assert 1 <= int(os.environ['ROS_DOMAIN_ID']) <= 101
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_topic_and_service_round_trip(ros):
    talker = ros.node('talker')
    listener = ros.node('listener')
    received = []
    listener.create_subscription(String, 'chatter', lambda m: received.append(m.data), 10)
    pub = talker.create_publisher(String, 'chatter', 10)
    ros.wait_for_subscribers(talker, 'chatter')

    def publish_until_heard():
        pub.publish(String(data='hello'))
        return bool(received)
    wait_until(publish_until_heard, timeout=10.0, period=0.05, what='chatter message')
    assert received[0] == 'hello'

    talker.create_service(Trigger, 'ping', lambda req, res: setattr(res, 'success', True) or res)
    response = ros.call(listener.create_client(Trigger, 'ping'), Trigger.Request())
    assert response.success


def test_close_shuts_down_context():
    harness = NodeHarness()
    harness.node('short_lived')
    harness.close()
    assert not harness.context.ok()
    assert not harness._thread.is_alive()
