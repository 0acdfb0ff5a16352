"""live_view: watch a demonstration live in Foxglove (the foxglove SDK's WebSocket server).

    ros2 run mo2mo_ros live_view --ros-args --params-file config/live_view.yaml
    # then in Foxglove: Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8765

A client may ask for the subprotocol foxglove.sdk.v1 (the SDK's name) or foxglove.websocket.v1
(its older name, all Lichtblick and older Foxglove apps offer): core/ws_front.py takes both at
the port and passes the connection to the SDK's server on a loopback port; a client offering
neither is answered 400 with the reason.

Subscribes leader/state, follower/state and motion/virtual_leader (mo2mo_msgs/RobotState; names
relative, so a namespace moves it with its robot pair) and serves, at `rate`:
  /live_view/scene   foxglove.SceneUpdate: tip/<robot> (a sphere and the external force arrow),
                     ink/<k> (the follower's ink trail, line strips as wide as the brush under its
                     Fz), paper (the plane z = 0); frame `frame_id`
  /live_view/<robot> JSON {t, x, y, z, fx, fy, fz} per robot, for Plot panels (/live_view/follower.fz)
and the graph's standard topics as they are (nodes/live_topics.py: <robot>/joint_states,
<robot>/external_wrench, leader/hand_wrench, <robot>/robot_description, /tf, /tf_static,
/diagnostics; CDR with their ros2msg definitions, as foxglove_bridge serves them), each
subscribed only while a client subscribes to it (the latched ones always, resent to a late client).
The scene is mo2mo_ros.core.live_scene's; this node only feeds it and sends what changed (all of
it to a client that subscribes). It costs the robot loop nothing noticeable: BEST_EFFORT keep-last
subscriptions of queue_depth (a publisher never waits for it; states beyond the depth between two
updates are dropped, not queued), taken at each update rather than one executor callback per
state, no callback blocks, nothing is encoded while no client subscribes. Every parameter is
read-only.
"""
from __future__ import annotations

import threading
import time
from urllib.parse import quote

import foxglove
from foxglove.channels import SceneUpdateChannel
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from mo2mo_msgs.msg import RobotState
from mo2mo_ros.bags import BagError, decode_robot_state
from mo2mo_ros.core.live_scene import (PLOT_SCHEMA, ROBOTS, STATE_TOPICS, LiveScene,
                                       frame_topic, to_scene_update)
from mo2mo_ros.core.ws_front import SubprotocolFront
from mo2mo_ros.nodes.common import STEADY_CLOCK, run_node
from mo2mo_ros.nodes.live_topics import TopicRelay
from mo2mo_ros.nodes.params import Param, declare_parameters


def parameters() -> list[Param]:
    positive = dict(low=0.0, low_open=True)
    return [
        Param('host', '127.0.0.1', "address the WebSocket server binds ('0.0.0.0': every interface)",
              pattern=r'\S+'),
        Param('port', 8765, 'WebSocket port (0: any free one, logged)', low=0, high=65535),
        Param('rate', 30.0, 'scene and plot updates per second', 'Hz', high=200.0, **positive),
        Param('queue_depth', 100, 'messages kept per robot state and relayed topic between two '
              'updates (BEST_EFFORT keep-last; 1 kHz / rate of them arrive)', 'messages', low=1),
        Param('frame_id', 'world', 'frame of the scene entities', pattern=r'\S+'),
        Param('trail_spacing', 0.0005, 'one ink trail point this far from the last', 'm', low=0.0),
        Param('max_trail_points', 20000, 'ink trail kept; beyond it the oldest goes', 'points',
              low=200),
        Param('arrow_scale', 0.01, 'force arrow length per newton', 'm/N', **positive),
        Param('tip_diameter', 0.006, 'diameter of the tip spheres', 'm', **positive),
    ]


#: the subprotocols foxglove-sdk's server speaks, and the older name of the same protocol that
#: Foxglove apps before the SDK (and Lichtblick until 2025-12) offer alone, taken at the front
SDK_PROTOCOLS = ('foxglove.sdk.v1', 'foxglove.sdk.v1.1')
PROTOCOL_ALIASES = {'foxglove.websocket.v1': 'foxglove.sdk.v1'}


def app_url(host: str, port: int) -> str:
    """The Foxglove app's link opening ws://host:port (as the SDK's app_url makes it)."""
    return ('https://app.foxglove.dev?ds=foxglove-websocket&ds.url='
            + quote(f'ws://{host}:{port}', safe=''))


class _SubscribeListener(foxglove.ServerListener):
    """A client subscribing to the scene gets all of it at the next update, one subscribing to a
    latched topic what it holds (called on the server's thread)."""

    def __init__(self, scene_topic: str, event: threading.Event):
        self.scene_topic, self.event = scene_topic, event
        self._lock = threading.Lock()
        self._new: set[str] = set()

    def on_subscribe(self, client, channel) -> None:
        if channel.topic == self.scene_topic:
            self.event.set()
        with self._lock:
            self._new.add(channel.topic)

    def take_new(self) -> set[str]:
        """The topics subscribed to since the last call."""
        with self._lock:
            new, self._new = self._new, set()
        return new


class LiveViewNode(Node):

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop('node_name', 'live_view'), **kwargs)
        values = declare_parameters(self, parameters())
        self.frame_id = values['frame_id']
        self.arrow_scale = values['arrow_scale']
        self.tip_diameter = values['tip_diameter']
        self.scene = LiveScene(trail_spacing_m=values['trail_spacing'],
                               max_trail_points=values['max_trail_points'])
        self.updates = 0                         # scene updates sent
        self._full = threading.Event()
        self._foxglove = foxglove.Context()       # this node's channels only (tests run several)
        scene_topic = frame_topic('scene')
        self.scene_channel = SceneUpdateChannel(scene_topic, context=self._foxglove)
        self.plot_channels = {robot: foxglove.Channel(frame_topic(robot), schema=PLOT_SCHEMA,
                                                      context=self._foxglove) for robot in ROBOTS}
        self._listener = _SubscribeListener(scene_topic, self._full)
        # clients connect to the front (core/ws_front.py: it takes the older subprotocol name
        # foxglove.websocket.v1 too), the SDK's server behind it on a loopback port of its own
        try:
            self.front = SubprotocolFront(values['host'], values['port'], 0, SDK_PROTOCOLS,
                                          PROTOCOL_ALIASES, log=self.get_logger().warning)
        except OSError as error:
            raise OSError(f'cannot serve on {values["host"]}:{values["port"]}: {error} '
                          '(the port parameter: another one, or 0 for any free one)') from None
        try:
            self.server = foxglove.start_server(
                name='mo2mo_ros live_view', host='127.0.0.1', port=0,
                context=self._foxglove, server_listener=self._listener)
        except Exception as error:  # noqa: BLE001 - the SDK's RuntimeError: a refused start
            self.front.close()
            raise OSError(f'cannot start the Foxglove server: {error}') from None
        self.front.backend_port = self.server.port
        self.port = self.front.port
        # The state subscriptions (and the relayed topics') live on a node no executor spins:
        # each update takes what arrived since the last one, as raw CDR. An executor callback per
        # state (2-3 kHz) cost a quarter of a core here. Names resolve as this node's would.
        self._taps = Node('_live_view_taps', context=self.context, use_global_arguments=False,
                          enable_rosout=False, start_parameter_services=False)
        self.relay = TopicRelay(self._taps, self.resolve_topic_name, self._foxglove,
                                values['queue_depth'])
        qos = QoSProfile(depth=values['queue_depth'], history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        self._state_subs = {
            robot: self._taps.create_subscription(RobotState, self.resolve_topic_name(topic),
                                                  lambda msg: None, qos)
            for robot, topic in STATE_TOPICS.items()}
        self.create_timer(1.0 / values['rate'], self._publish, clock=STEADY_CLOCK)
        self.get_logger().info(
            f'live view on ws://{values["host"]}:{self.port} ({scene_topic}, '
            f'{frame_topic("<robot>")}, {len(self.relay.relays)} standard topics; subprotocol '
            f'{" or ".join(SDK_PROTOCOLS[:1] + tuple(PROTOCOL_ALIASES))}); Foxglove: '
            f'{app_url(values["host"], self.port)}')

    def _take_states(self) -> None:
        add = self.scene.add_state
        for robot, subscription in self._state_subs.items():
            take = subscription.handle.take_message
            while (taken := take(RobotState, True)) is not None:   # raw CDR: a struct unpack
                try:
                    stamp_ns, values = decode_robot_state(taken[0])
                except BagError as error:
                    self.get_logger().error(f'{robot}: {error}', throttle_duration_sec=5.0)
                    continue
                add(robot, stamp_ns, values[0:3], values[6:9])

    def _publish(self) -> None:
        self._take_states()
        self.relay.pump(self._listener.take_new())
        full = self._full.is_set()
        if not (self.scene_channel.has_sinks()
                or any(c.has_sinks() for c in self.plot_channels.values())):
            return                                # nobody watches: encode nothing
        self._full.clear()
        frame = self.scene.update(full=full)
        if not (frame.tips or frame.chunks or frame.deleted or full):
            return
        now = time.time_ns()
        self.scene_channel.log(to_scene_update(
            frame, now, self.frame_id, self.tip_diameter, self.arrow_scale, paper=full),
            log_time=now)
        self.updates += 1
        for robot, tip in frame.tips.items():
            self.plot_channels[robot].log(tip.plot_sample(), log_time=now)

    def destroy_node(self):
        front = getattr(self, 'front', None)
        if front is not None:
            front.close()
            self.front = None
        server = getattr(self, 'server', None)
        if server is not None:
            server.stop()
            self.server = None
        relay = getattr(self, 'relay', None)
        if relay is not None:
            relay.close()
            self.relay = None
        taps = getattr(self, '_taps', None)
        if taps is not None:
            taps.destroy_node()
            self._taps = None
        return super().destroy_node()


def main(args=None):
    run_node(LiveViewNode, args)


if __name__ == '__main__':
    main()
