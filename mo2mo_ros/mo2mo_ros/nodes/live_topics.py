"""The standard ROS topics live_view serves besides its scene, relayed as they are.

Each topic gets a Foxglove channel of its resolved ROS name (/follower/joint_states; in
/pair2: /pair2/follower/joint_states), message encoding `cdr`, schema its `ros2msg` definition
(the text rosbag2's MCAP files carry), so Foxglove decodes it as it does a foxglove_bridge or
MCAP bag's: the 3D panel takes /tf, /tf_static and a URDF layer on <robot>/robot_description;
Plot panels /follower/joint_states.position[0], /follower/external_wrench.wrench.force.z;
the Diagnostics panels /diagnostics. The message bytes are the CDR taken from DDS, never decoded.

Cost: a live topic (latched False) is subscribed only while a client subscribes to its channel,
because the sims build JointState, WrenchStamped and TF only while someone subscribes; taken at
each view update like the states (BEST_EFFORT keep-last of queue_depth: beyond it between two
updates the oldest are dropped, a publisher never waits). A latched topic (robot_description,
/tf_static) stays subscribed (transient_local, once per publisher) and what it holds is sent
again to every client that subscribes later, /tf_static merged per child frame as tf2 keeps it.
"""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
import foxglove
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from mo2mo_ros.bags import message_definition
from mo2mo_ros.core.names import (EXTERNAL_WRENCH, HAND_WRENCH, JOINT_STATES, LEADER, ROBOT_DESCRIPTION, ROLES,
                                   robot_topic)
from mo2mo_ros.nodes.common import LATCHED_QOS
from mo2mo_ros.nodes.diagnostics import TOPIC as DIAGNOSTICS_TOPIC


@dataclass(frozen=True)
class Relayed:
    """A topic live_view relays: relative names are its pair's, absolute ones global."""
    topic: str
    msg_type: type
    latched: bool = False

    @property
    def type_name(self) -> str:
        return f'{self.msg_type.__module__.split(".")[0]}/msg/{self.msg_type.__name__}'


#: What the graph's drivers publish as standard interfaces (nodes/sim_robot.py, the operator's
#: hand wrench); /tf and /tf_static are global as the recorder records them, one TF tree
STANDARD_TOPICS = (
    *(Relayed(robot_topic(role, JOINT_STATES), JointState) for role in ROLES),
    *(Relayed(robot_topic(role, EXTERNAL_WRENCH), WrenchStamped) for role in ROLES),
    Relayed(robot_topic(LEADER, HAND_WRENCH), WrenchStamped),
    *(Relayed(robot_topic(role, ROBOT_DESCRIPTION), String, latched=True) for role in ROLES),
    Relayed('/tf', TFMessage),
    Relayed('/tf_static', TFMessage, latched=True),
    Relayed(DIAGNOSTICS_TOPIC, DiagnosticArray),
)


class _Relay:
    def __init__(self, spec: Relayed, name: str, channel: foxglove.Channel):
        self.spec, self.name, self.channel = spec, name, channel
        self.subscription = None
        self.held: bytes | None = None          # a latched topic's last (/tf_static: merged)
        self.static: dict = {}                  # /tf_static: child frame -> TransformStamped
        self.relayed = 0                        # messages sent to the channel


class TopicRelay:
    """Channels on `context` for STANDARD_TOPICS resolved by `resolve` (the view node's names),
    subscribed on `taps` (a node no executor spins); pump() at each view update."""

    def __init__(self, taps: Node, resolve: Callable[[str], str], context: foxglove.Context,
                 depth: int, topics=STANDARD_TOPICS):
        self._taps = taps
        self._live_qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                                    reliability=ReliabilityPolicy.BEST_EFFORT)
        self._latched_qos = QoSProfile(depth=depth, history=LATCHED_QOS.history,
                                       reliability=LATCHED_QOS.reliability,
                                       durability=LATCHED_QOS.durability)
        self.relays: dict[str, _Relay] = {}
        for spec in topics:
            name = resolve(spec.topic)
            schema = foxglove.Schema(name=spec.type_name, encoding='ros2msg',
                                     data=message_definition(spec.type_name).encode())
            relay = _Relay(spec, name, foxglove.Channel(name, schema=schema, message_encoding='cdr',
                                                        context=context))
            if spec.latched:
                relay.subscription = self._subscribe(relay)
            self.relays[name] = relay

    def _subscribe(self, relay: _Relay):
        qos = self._latched_qos if relay.spec.latched else self._live_qos
        return self._taps.create_subscription(relay.spec.msg_type, relay.name, lambda msg: None,
                                              qos)

    def subscribed(self) -> list[str]:
        """The topics subscribed now."""
        return sorted(n for n, r in self.relays.items() if r.subscription is not None)

    def pump(self, new_subscribers=()) -> None:
        """Follow the clients' subscriptions, relay what arrived, send what a latched topic holds
        to the channels in new_subscribers (their names)."""
        for name, relay in self.relays.items():
            watched = relay.channel.has_sinks()
            if not relay.spec.latched:
                if watched and relay.subscription is None:
                    relay.subscription = self._subscribe(relay)
                elif not watched and relay.subscription is not None:
                    self._taps.destroy_subscription(relay.subscription)
                    relay.subscription = None
            if relay.subscription is not None:
                self._take(relay, watched)
            if name in new_subscribers and relay.held is not None:
                relay.channel.log(relay.held, log_time=time.time_ns())
                relay.relayed += 1

    def _take(self, relay: _Relay, watched: bool) -> None:
        take = relay.subscription.handle.take_message
        msg_type = relay.spec.msg_type
        while (taken := take(msg_type, True)) is not None:       # raw CDR
            data, info = taken
            if relay.spec.latched:
                self._hold(relay, data)
            if watched:
                relay.channel.log(data, log_time=info.get('received_timestamp') or time.time_ns())
                relay.relayed += 1

    @staticmethod
    def _hold(relay: _Relay, data: bytes) -> None:
        if relay.spec.msg_type is not TFMessage:
            relay.held = data
            return
        for transform in deserialize_message(data, TFMessage).transforms:
            relay.static[transform.child_frame_id] = transform
        relay.held = serialize_message(TFMessage(transforms=list(relay.static.values())))

    def close(self) -> None:
        for relay in self.relays.values():
            if relay.subscription is not None:
                self._taps.destroy_subscription(relay.subscription)
                relay.subscription = None
