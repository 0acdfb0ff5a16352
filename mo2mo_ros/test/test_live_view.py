"""live_view: the scene core (ink trail widths, chunks, resets), and the node over real DDS served to a
real Foxglove WebSocket client (foxglove.sdk.v1 / foxglove.websocket.v1 over a socket: handshake, advertise,
subscribe, binary message data; the SceneUpdate decoded with the protobuf schema the server
advertises), whose tips, ink and plots are the states sent; the standard topics of a real sim_robot
relayed as ROS 2 messages (decoded by rosbags from the advertised ros2msg schema), subscribed only while
watched, the latched ones to a late client; the docs' picture renders."""
import base64
import hashlib
import json
import math
import os
from pathlib import Path
import re
import socket
import struct
import subprocess
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
import yaml

from mo2mo_msgs.msg import RobotState
from mo2mo_ros.core.live_scene import (COLORS, INK, InkModel, LiveScene, SceneFrame,
                                       arrow_orientation, frame_topic, render_live_view,
                                       to_scene_update)
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.nodes.common import CONTROL_QOS, robot_state
from mo2mo_ros.nodes.live_view import LiveViewNode
from mo2mo_ros.nodes.motion_copy_system import section_node
from mo2mo_ros.nodes.params import ParameterError
from mo2mo_ros.testing import wait_until
from mo2mo_ros.tools.processes import NodeProcess, ros2_run_path

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'live_view.yaml'
INK_MODEL = InkModel()


# -- a Foxglove WebSocket client, from the standard library ------------------------------------------
class Refused(Exception):
    """The server answered the upgrade with another status than 101: (status line, body)."""


class FoxgloveClient:
    """The Foxglove WebSocket protocol: text frames are JSON ops, binary frames start with an opcode
    (0x01: message data). foxglove-sdk speaks it as foxglove.sdk.v1 (the same ops as
    foxglove.websocket.v1, which older servers name it); the Foxglove app offers both."""

    PROTOCOLS = ('foxglove.sdk.v1', 'foxglove.websocket.v1')

    def __init__(self, port: int, timeout: float = 10.0, protocols: tuple[str, ...] = PROTOCOLS):
        self.sock = socket.create_connection(('127.0.0.1', port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        offer = f'Sec-WebSocket-Protocol: {", ".join(protocols)}\r\n' if protocols else ''
        self.sock.sendall((f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                           f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                           f'Sec-WebSocket-Version: 13\r\n{offer}\r\n').encode())
        self.buffer = b''
        while b'\r\n\r\n' not in self.buffer:
            self._receive()
        head, self.buffer = self.buffer.split(b'\r\n\r\n', 1)
        lines = head.decode().split('\r\n')
        headers = {k.strip().lower(): v.strip() for k, v in (h.split(':', 1) for h in lines[1:])}
        if lines[0].split()[1] != '101':          # a refusal: its status line and its reason
            while len(self.buffer) < int(headers.get('content-length', 0)):
                self._receive()
            self.sock.close()
            raise Refused(lines[0], self.buffer.decode(errors='replace'))
        accept = base64.b64encode(hashlib.sha1(
            (key + '258EAFA5-E914-47DA-95CA-C5AB0DC85B11').encode()).digest()).decode()
        assert headers['sec-websocket-accept'] == accept
        assert headers['sec-websocket-protocol'] in protocols    # one it offered, as RFC 6455
        self.protocol = headers['sec-websocket-protocol']
        self.channels = {}          # topic -> advertised channel
        self.server_info = None

    def _receive(self) -> None:
        data = self.sock.recv(1 << 16)
        if not data:
            raise ConnectionError('the server closed the connection')
        self.buffer += data

    def _read(self, n: int) -> bytes:
        while len(self.buffer) < n:
            self._receive()
        data, self.buffer = self.buffer[:n], self.buffer[n:]
        return data

    def _send(self, opcode: int, payload: bytes) -> None:
        mask = os.urandom(4)
        n = len(payload)
        size = (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack('>H', n)
                if n < 1 << 16 else bytes([0x80 | 127]) + struct.pack('>Q', n))
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(bytes([0x80 | opcode]) + size + mask + masked)

    def send(self, op: dict) -> None:
        self._send(0x1, json.dumps(op).encode())

    def message(self):
        """The next message: ('text', dict) or ('binary', bytes)."""
        parts, kind = [], None
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            n = struct.unpack('>H', self._read(2))[0] if n == 126 else \
                struct.unpack('>Q', self._read(8))[0] if n == 127 else n
            payload = self._read(n)
            opcode = b0 & 0x0F
            if opcode == 0x9:
                self._send(0xA, payload)                    # ping: pong
                continue
            if opcode == 0x8:
                raise ConnectionError('the server closed the connection')
            kind = kind or opcode
            parts.append(payload)
            if b0 & 0x80:
                data = b''.join(parts)
                if kind == 0x1:
                    op = json.loads(data)
                    if op['op'] == 'serverInfo':
                        self.server_info = op
                    elif op['op'] == 'advertise':
                        self.channels.update({c['topic']: c for c in op['channels']})
                    return 'text', op
                return 'binary', data

    def until(self, predicate, timeout: float = 10.0, what: str = 'a message'):
        """Read messages until predicate(kind, message) returns something (returned)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = predicate(*self.message())
            if found is not None:
                return found
        raise TimeoutError(f'no {what} after {timeout} s')

    def close(self) -> None:
        try:
            self._send(0x8, struct.pack('>H', 1000))           # a normal closure
        except OSError:
            pass
        self.sock.close()


# -- protobuf, decoded with the schema the server advertises -------------------------------------------
def _varint(data: bytes, i: int):
    value = shift = 0
    while True:
        b = data[i]
        value |= (b & 0x7F) << shift
        i, shift = i + 1, shift + 7
        if not b & 0x80:
            return value, i


def wire_fields(data: bytes):
    """(field number, wire type, raw value) of a protobuf message."""
    i = 0
    while i < len(data):
        key, i = _varint(data, i)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _varint(data, i)
        elif wire == 1:
            value, i = data[i:i + 8], i + 8
        elif wire == 2:
            n, i = _varint(data, i)
            value, i = data[i:i + n], i + n
        elif wire == 5:
            value, i = data[i:i + 4], i + 4
        else:
            raise ValueError(f'wire type {wire}')
        yield number, wire, value


def message_types(file_descriptor_set: bytes) -> dict:
    """'.package.Name' -> {field number: (name, type, repeated, type name)} (descriptor.proto)."""
    types = {}

    def add(prefix, descriptor):
        fields, name = {}, ''
        for number, _, value in wire_fields(descriptor):
            if number == 1:
                name = value.decode()
            elif number == 2:
                f = {n: v for n, _, v in wire_fields(value)}
                fields[f[3]] = (f[1].decode(), f[5], f.get(4) == 3, f.get(6, b'').decode())
        for number, _, value in wire_fields(descriptor):
            if number == 3:
                add(f'{prefix}.{name}', value)
        types[f'{prefix}.{name}'] = fields

    for _, _, file in wire_fields(file_descriptor_set):
        package = ''.join(v.decode() for n, _, v in wire_fields(file) if n == 2)
        for number, _, value in wire_fields(file):
            if number == 4:
                add('.' + package if package else '', value)
    return types


_SCALARS = {1: '<d', 2: '<f', 6: '<Q', 7: '<I', 15: '<i', 16: '<q'}


def decode(types: dict, type_name: str, data: bytes) -> dict:
    fields = types[type_name]
    out = {name: [] if repeated else (None if kind == 11 else '' if kind == 9 else 0)
           for name, kind, repeated, _ in fields.values()}
    for number, wire, value in wire_fields(data):
        if number not in fields:
            continue
        name, kind, repeated, sub = fields[number]
        if kind == 11:
            items = [decode(types, sub, value)]
        elif kind in (9, 12):
            items = [value.decode() if kind == 9 else value]
        elif kind in _SCALARS:
            fmt = _SCALARS[kind]
            items = [v for (v,) in struct.iter_unpack(fmt, value)]   # packed or single
        else:                                               # varints: ints, bools, enums
            if wire == 2:
                items, i = [], 0
                while i < len(value):
                    v, i = _varint(value, i)
                    items.append(v)
            else:
                items = [value]
        if repeated:
            out[name] += items
        else:
            out[name] = items[-1]
    return out


# -- the core, without ROS ---------------------------------------------------------------------------
def stroke(scene, n=40, start_ns=0, fz=lambda k: 0.5 + 0.05 * k, x0=0.10):
    for k in range(n):
        scene.add_state('follower', start_ns + k * 1_000_000, (x0 + 0.001 * k, 0.10, 0.0),
                        (0.0, 0.0, fz(k)))


def test_the_trail_is_the_inked_path_with_the_brush_width_of_its_force():
    scene = LiveScene(trail_spacing_m=0.0005, chunk_points=8, width_step_m=1e-9)
    stroke(scene, 10, fz=lambda k: 0.0 if k in (4, 5) else 0.5 + 0.3 * k)   # lifted at 4, 5
    points = scene.trail_points()
    assert [round(p[0], 6) for p in points] == [0.1, 0.101, 0.102, 0.103, 0.106, 0.107, 0.108,
                                                0.109]
    assert [p[4] for p in points] == [True, False, False, False, True, False, False, False]
    expected = [INK_MODEL.width(0.5 + 0.3 * k) for k in (0, 1, 2, 3, 6, 7, 8, 9)]
    assert [p[3] for p in points] == pytest.approx(expected)
    assert INK_MODEL.width(100.0) == INK_MODEL.width_max_m      # capped, as the report's ink
    runs = scene.snapshot().chunks['ink/0']
    # a run per width (widths all differ here), strokes not joined across the lift
    assert [len(r.points) for r in runs] == [2, 2, 2, 2, 2, 2]
    assert runs[2].points[-1][0] == pytest.approx(0.103) and runs[3].points[0][0] == pytest.approx(0.106)
    assert [r.width for r in runs] == pytest.approx(expected[1:4] + expected[5:])
    # the leader leaves no ink, whatever its force; the tips are the last states
    scene.add_state('leader', 9_000_000, (0.2, 0.1, 0.01), (0.0, 0.0, 5.0))
    assert len(scene.trail_points()) == 8
    assert scene.tips['leader'].position == (0.2, 0.1, 0.01)
    assert scene.tips['follower'].force == (0.0, 0.0, pytest.approx(0.5 + 0.3 * 9))


def test_updates_send_a_full_chunk_once_the_open_one_as_it_grows_and_all_to_a_new_subscriber():
    scene = LiveScene(trail_spacing_m=0.0, chunk_points=10, max_trail_points=30)
    stroke(scene, 25, fz=lambda k: 1.0)
    first = scene.update()
    assert sorted(first.chunks) == ['ink/0', 'ink/1', 'ink/2'] and set(first.tips) == {'follower'}
    # chunk 1 starts at chunk 0's last point: the trail has no gap
    assert first.chunks['ink/1'][0].points[0] == first.chunks['ink/0'][-1].points[-1]
    assert scene.update().chunks == {} and scene.update().tips == {}
    stroke(scene, 1, start_ns=30_000_000, fz=lambda k: 1.0, x0=0.2)
    assert list(scene.update().chunks) == ['ink/2']              # only the open chunk
    stroke(scene, 10, start_ns=40_000_000, fz=lambda k: 1.0, x0=0.21)
    grown = scene.update()                                       # 36 points: chunk 0 goes
    assert grown.deleted == ['ink/0'] and sorted(grown.chunks) == ['ink/2', 'ink/3']
    assert len(scene.trail_points()) == 26
    assert sorted(scene.update(full=True).chunks) == ['ink/1', 'ink/2', 'ink/3']
    # a stamp going back (a reset, a new run): the old ink is deleted, new ink gets new ids
    stroke(scene, 3, start_ns=0, fz=lambda k: 1.0)
    reset = scene.update()
    assert reset.deleted == ['ink/1', 'ink/2', 'ink/3'] and list(reset.chunks) == ['ink/4']
    assert len(scene.trail_points()) == 3
    # non-finite states are not drawn
    scene.add_state('follower', 5_000_000, (math.nan, 0.0, 0.0), (0.0, 0.0, 1.0))
    assert scene.tips['follower'].stamp_ns == 2_000_000


def test_arrows_point_along_the_force():
    def rotate(q, v):
        x, y, z, w = q
        u = np.array([x, y, z])
        v = np.asarray(v, float)
        return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))
    for force in [(0, 0, 3.0), (1, 0, 0), (-2, 0, 0), (0.3, -0.4, 1.2), (0, 1e-3, 0)]:
        direction = np.asarray(force) / np.linalg.norm(force)
        assert rotate(arrow_orientation(force), (1, 0, 0)) == pytest.approx(direction, abs=1e-12)


def test_the_docs_picture_renders_the_scene(tmp_path):
    scene = LiveScene()
    t = np.linspace(0.0, 2.0, 2001)
    follower = np.stack([0.06 + 0.04 * t, 0.10 + 0.02 * np.sin(3 * t), np.zeros_like(t)], axis=1)
    force = np.stack([np.zeros_like(t), np.zeros_like(t), 2.0 * np.sin(np.pi * t / 2) ** 2], axis=1)
    motions = {'follower': Motion(t, follower, force), 'leader': Motion(t, follower + [0, 0, 0.002],
                                                                        -force)}
    for k in range(len(t)):
        for robot, m in motions.items():
            scene.add_state(robot, k * 1_000_000, m.position[k], m.force[k])
    frame = scene.snapshot()
    inked = render_live_view(frame, tmp_path / 'live.png', plots=motions)
    dry = render_live_view(SceneFrame(tips=frame.tips), tmp_path / 'dry.png', plots=motions)
    from PIL import Image

    def near(path, rgba, tolerance=12):
        image = np.asarray(Image.open(path).convert('RGB'), float)
        return int((np.abs(image - 255 * np.array(rgba[:3])).max(axis=2) < tolerance).sum())
    assert Image.open(inked).size == (1300, 650)
    assert near(inked, INK) > near(dry, INK) + 2000                # the ink is drawn
    for robot in motions:                                          # tips, arrows, plot lines
        assert near(inked, COLORS[robot], 40) > 300


# -- the node ----------------------------------------------------------------------------------------
def test_code_defaults_equal_the_shipped_yaml_and_bad_values_are_refused(ros):
    (name, section), = yaml.safe_load(CONFIG.read_text()).items()
    node = ros.add(LiveViewNode, parameter_overrides=[Parameter('port', value=0)])
    assert section_node(name) == node.get_fully_qualified_name()
    shipped = section['ros__parameters']
    declared = {k: node.get_parameter(k).value for k in shipped}
    assert declared == {**shipped, 'port': 0}
    assert set(node.get_parameters_by_prefix('')) - {'use_sim_time', 'start_type_description_service'} \
        == set(shipped)
    assert shipped['port'] == 8765 and shipped['host'] == '127.0.0.1'
    # names are relative: a namespace moves the view with its robot pair
    ros.add(LiveViewNode, namespace='pair2', parameter_overrides=[Parameter('port', value=0)])
    probe = ros.node('namespace_probe')
    for topic in ('/pair2/leader/state', '/pair2/follower/state', '/pair2/motion/virtual_leader'):
        ros.wait_for_subscribers(probe, topic)
    for values, says in ((dict(port=70000), 'port = 70000'), (dict(rate=0.0), 'rate = 0.0'),
                         (dict(queue_depth=0), 'queue_depth = 0')):
        with pytest.raises(ParameterError, match=says):
            LiveViewNode(context=ros.context, node_name='refused',
                         parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
    with pytest.raises(OSError, match='cannot serve on'):          # the port is taken
        LiveViewNode(context=ros.context, node_name='refused',
                     parameter_overrides=[Parameter('port', value=node.port)])


def test_a_foxglove_client_receives_the_scene_and_the_plots(ros):
    view = ros.add(LiveViewNode, parameter_overrides=[Parameter('port', value=0)])
    probe = ros.node('live_probe')
    publishers = {robot: probe.create_publisher(RobotState, topic, CONTROL_QOS)
                  for robot, topic in (('leader', '/leader/state'), ('follower', '/follower/state'),
                                       ('virtual_leader', '/motion/virtual_leader'))}
    for topic in ('/leader/state', '/follower/state', '/motion/virtual_leader'):
        ros.wait_for_subscribers(probe, topic)

    sent = {}                                                     # stamp -> follower state

    def publish(robot, k, position, force):
        publishers[robot].publish(robot_state(k * 1_000_000, robot, position, [0, 0, 0], force))
        if robot == 'follower':
            sent[k * 1_000_000] = (tuple(position), tuple(force))

    # a stroke written before the viewer connects: the client must get it all when it subscribes
    for k in range(60):
        publish('follower', k, [0.05 + 0.001 * k, 0.1, -0.001], [0.0, 0.0, 0.5 + 0.04 * k])
        publish('leader', k, [0.05 + 0.001 * k, 0.1, 0.001], [0.1, -0.2, -0.5 - 0.04 * k])
        time.sleep(0.001)
    last = {'follower': ([0.12, 0.11, -0.002], [0.2, 0.0, 2.5]),
            'leader': ([0.121, 0.111, 0.003], [-0.3, 0.4, -2.4]),
            'virtual_leader': ([0.119, 0.109, 0.0], [0.0, 0.0, 2.2])}
    # best effort: repeat the final states until the view has them
    wait_until(lambda: [publish(r, 100, *s) for r, s in last.items()] and all(
        view.scene.tips.get(r) and view.scene.tips[r].stamp_ns == 100_000_000 for r in last),
        10, period=0.05, what='the final states in the view')
    assert len(view.scene.trail_points()) > 10

    client = FoxgloveClient(view.port)
    try:
        client.until(lambda kind, op: kind == 'text' and frame_topic('scene') in client.channels
                     and frame_topic('follower') in client.channels or None, what='the advertise')
        assert client.server_info['name'] == 'mo2mo_ros live_view'
        scene_channel = client.channels[frame_topic('scene')]
        plot_channel = client.channels[frame_topic('follower')]
        assert (scene_channel['encoding'], scene_channel['schemaName']) == ('protobuf',
                                                                           'foxglove.SceneUpdate')
        assert plot_channel['encoding'] == 'json'
        types = message_types(base64.b64decode(scene_channel['schema']))
        client.send({'op': 'subscribe', 'subscriptions': [
            {'id': 1, 'channelId': scene_channel['id']}, {'id': 2, 'channelId': plot_channel['id']}]})

        def data(subscription):
            def match(kind, message):
                if kind == 'binary' and message[0] == 0x01:
                    sub, _log_time = struct.unpack_from('<IQ', message, 1)
                    if sub == subscription:
                        return message[13:]
            return match

        # a subscriber gets the whole scene (the paper only comes with it)
        def whole_scene(kind, message):
            payload = data(1)(kind, message)
            if payload is not None:
                entities = {e['id']: e for e in
                            decode(types, '.foxglove.SceneUpdate', payload)['entities']}
                return entities if 'paper' in entities else None
        entities = client.until(whole_scene, what='the whole scene')
        assert {'tip/leader', 'tip/follower', 'tip/virtual_leader', 'paper'} <= set(entities)
        for robot, (position, force) in last.items():
            tip = entities[f'tip/{robot}']
            assert tip['frame_id'] == 'world'
            (sphere,), (arrow,) = tip['spheres'], tip['arrows']
            centre = sphere['pose']['position']
            assert [centre['x'], centre['y'], centre['z']] == pytest.approx(position, abs=1e-12)
            length = np.linalg.norm(force) * view.arrow_scale
            assert arrow['shaft_length'] + arrow['head_length'] == pytest.approx(length)
            q = arrow['pose']['orientation']
            assert [q['x'], q['y'], q['z'], q['w']] == pytest.approx(arrow_orientation(force))
        # the ink: every point a follower state sent, as wide as the brush under its Fz
        ink = [e for i, e in entities.items() if i.startswith('ink/')]
        points = [(line['thickness'], p) for e in ink for line in e['lines'] for p in line['points']]
        assert len(points) > 10
        by_position = {round(s[0][0], 9): s for s in sent.values()}
        for thickness, p in points:
            position, force = by_position[round(p['x'], 9)]
            assert [p['x'], p['y'], p['z']] == pytest.approx(position, abs=1e-12)
        for e in ink:
            for line in e['lines']:
                fz = by_position[round(line['points'][-1]['x'], 9)][1][2]
                assert line['thickness'] == pytest.approx(INK_MODEL.width(fz), abs=0.00013)
        assert max(p['x'] for _, p in points) == pytest.approx(0.12)

        # the plot channel: the follower's state as JSON
        sample = json.loads(client.until(data(2), what='a plot sample'))
        assert sample == pytest.approx(dict(t=0.1, x=0.12, y=0.11, z=-0.002, fx=0.2, fy=0.0, fz=2.5))

        # live: a new state moves the tip in the next update
        moved = ([0.125, 0.112, -0.001], [0.0, 0.0, 1.0])

        wait_until(lambda: publish('follower', 101, *moved) or
                   view.scene.tips['follower'].stamp_ns == 101_000_000, 10, period=0.05,
                   what='the moved state in the view')

        def moved_tip(kind, message):
            payload = data(1)(kind, message)
            if payload is not None:
                for e in decode(types, '.foxglove.SceneUpdate', payload)['entities']:
                    if e['id'] == 'tip/follower':
                        c = e['spheres'][0]['pose']['position']
                        if c['x'] == pytest.approx(moved[0][0]):
                            return c
        centre = client.until(moved_tip, what='the moved follower tip')
        assert [centre['x'], centre['y'], centre['z']] == pytest.approx(moved[0])
    finally:
        client.close()
    assert view.updates >= 2


def test_a_client_offering_only_the_older_subprotocol_name_is_served_and_others_told_why(ros):
    """foxglove.websocket.v1 alone (Lichtblick, older Foxglove apps): answered with that name and
    served the whole protocol (the SDK's server took only foxglove.sdk.v1: HTTP 400 "Missing
    expected sec-websocket-protocol header"); a client offering neither name gets 400 with the
    names it could offer."""
    view = ros.add(LiveViewNode, parameter_overrides=[Parameter('port', value=0)])
    probe = ros.node('live_probe_v1')
    follower = probe.create_publisher(RobotState, '/follower/state', CONTROL_QOS)
    ros.wait_for_subscribers(probe, '/follower/state')
    k = iter(range(1, 1_000_000))                # a state every 10 ms: plot samples to send
    probe.create_timer(0.01, lambda: follower.publish(robot_state(
        next(k) * 1_000_000, 'follower', [0.1, 0.2, -0.001], [0, 0, 0], [0, 0, 1.5])))
    for protocols in (('foxglove.websocket.v1',), ('foxglove.sdk.v1',),
                      ('x.other', 'foxglove.websocket.v1')):
        client = FoxgloveClient(view.port, protocols=protocols)
        try:
            assert client.protocol == protocols[-1], (protocols, client.protocol)
            client.until(lambda kind, op: frame_topic('follower') in client.channels or None,
                         what='the advertise')
            assert client.server_info['name'] == 'mo2mo_ros live_view'
            channel = client.channels[frame_topic('follower')]
            client.send({'op': 'subscribe', 'subscriptions': [{'id': 7, 'channelId': channel['id']}]})

            def sample(kind, message):
                if kind == 'binary' and message[0] == 0x01 and \
                        struct.unpack_from('<I', message, 1)[0] == 7:
                    return json.loads(message[13:])
            got = client.until(sample, what='a plot sample through the front')
            assert got['x'] == pytest.approx(0.1) and got['fz'] == pytest.approx(1.5), got
        finally:
            client.close()
    for protocols in (('x.other', 'foxglove.websocket.v2'), ()):
        with pytest.raises(Refused) as refused:
            FoxgloveClient(view.port, protocols=protocols)
        status, reason = refused.value.args
        assert status.split()[1] == '400', status
        assert 'foxglove.sdk.v1' in reason and 'foxglove.websocket.v1' in reason, reason
        assert (', '.join(protocols) or 'none') in reason, reason
    assert view.front.renamed == 2 and view.front.refused == 2


def test_the_scene_update_encodes_what_the_frame_holds():
    scene = LiveScene(trail_spacing_m=0.0)
    stroke(scene, 5, fz=lambda k: 1.0)
    update = to_scene_update(scene.update(), 1_700_000_000_123_456_789, 'paper_frame')
    from foxglove.messages import SceneUpdate
    types = message_types(SceneUpdate.get_schema().data)
    decoded = decode(types, '.foxglove.SceneUpdate', update.encode())
    tip, ink = decoded['entities']
    assert (tip['id'], ink['id'], tip['frame_id']) == ('tip/follower', 'ink/0', 'paper_frame')
    assert tip['timestamp'] == {'seconds': 1_700_000_000, 'nanos': 123_456_789}
    (line,) = ink['lines']
    assert [p['x'] for p in line['points']] == pytest.approx([0.1, 0.101, 0.102, 0.103, 0.104])
    assert line['thickness'] == pytest.approx(round(INK_MODEL.width(1.0) / 0.00025) * 0.00025)


def test_the_executable_serves_a_client_stops_on_sigint_and_refuses_bad_parameters(tmp_path):
    view = NodeProcess('live_view', ['--params-file', str(CONFIG), '-p', 'port:=0'],
                       tmp_path / 'live_view.log')
    try:
        wait_until(lambda: 'live view on ws://' in view.log_tail(20) or not view.alive(), 60.0,
                   what='live_view to serve')
        assert view.alive(), view.log_tail()
        port = int(re.search(r'ws://127\.0\.0\.1:(\d+) ', view.log_tail(20)).group(1))
        client = FoxgloveClient(port)
        try:
            client.until(lambda kind, op: kind == 'text' and op['op'] == 'advertise' or None,
                         what='the advertise')
            assert {frame_topic(n) for n in ('scene', 'leader', 'follower', 'virtual_leader')} \
                <= set(client.channels)
        finally:
            client.close()
    finally:
        code = view.stop()
    assert code == 0 and 'Traceback' not in view.log_tail(200), view.log_tail(200)
    refused = subprocess.run([str(ros2_run_path('mo2mo_ros', 'live_view')), '--ros-args',
                              '-p', 'rate:=0.0'], capture_output=True, text=True, timeout=60)
    assert refused.returncode == 1
    assert 'cannot start' in refused.stderr and 'rate = 0.0' in refused.stderr, refused.stderr


# -- the standard topics, relayed ---------------------------------------------------------------------
PAIR = 'lvpair'                                   # the view's namespace: it serves this pair


def cdr_decoder(channel: dict):
    """Decode a channel's messages from what the server advertises alone (its ros2msg schema),
    with rosbags, as Foxglove decodes a ROS 2 connection's."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg'), channel
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel['schema'], channel['schemaName']))
    return lambda data: store.deserialize_cdr(data, channel['schemaName'])


def test_a_foxglove_client_gets_the_standard_topics_of_the_views_pair_as_ros2_messages(ros):
    from mo2mo_msgs.msg import RobotCommand
    from mo2mo_ros.core.paths import urdf_path
    from mo2mo_ros.robots.urdf import prefixed
    from mo2mo_ros.nodes.sim_robot import SimRobotNode
    ns = f'{PAIR}/follower'
    base = [0.3, -0.2, 0.05]
    robot = ros.add(SimRobotNode, namespace='/' + ns, parameter_overrides=[
        Parameter(k, value=v) for k, v in dict(role='follower', home=[0.1, 0.1, 0.02],
                                               publish_clock=False, base_position=base,
                                               tf_divisor=1).items()])
    view = ros.add(LiveViewNode, namespace='/' + PAIR, parameter_overrides=[Parameter('port', value=0)])
    topics = {f'/{ns}/joint_states': 'sensor_msgs/msg/JointState',
              f'/{ns}/external_wrench': 'geometry_msgs/msg/WrenchStamped',
              f'/{PAIR}/leader/joint_states': 'sensor_msgs/msg/JointState',
              f'/{PAIR}/leader/hand_wrench': 'geometry_msgs/msg/WrenchStamped',
              f'/{ns}/robot_description': 'std_msgs/msg/String',
              f'/{PAIR}/leader/robot_description': 'std_msgs/msg/String',
              '/tf': 'tf2_msgs/msg/TFMessage', '/tf_static': 'tf2_msgs/msg/TFMessage',
              '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
    # nothing watches yet: only the latched topics are subscribed, the sim builds no JointState
    latched = sorted([f'/{ns}/robot_description', f'/{PAIR}/leader/robot_description', '/tf_static'])
    assert view.relay.subscribed() == latched
    assert robot.joint_state_pub.get_subscription_count() == 0
    probe = ros.node('relay_probe')
    states = {}
    probe.create_subscription(RobotState, f'/{ns}/state',
                              lambda m: states.setdefault(m.header.stamp.sec * 10**9
                                                          + m.header.stamp.nanosec, m), 1000)
    command = ros.publisher(probe, RobotCommand, f'/{ns}/command')

    client = FoxgloveClient(view.port)
    try:
        client.until(lambda kind, op: set(topics) <= set(client.channels) or None,
                     what='the standard channels advertised')
        decoders = {}
        for topic, type_name in topics.items():
            assert client.channels[topic]['schemaName'] == type_name, client.channels[topic]
            decoders[topic] = cdr_decoder(client.channels[topic])
        watched = [f'/{ns}/joint_states', f'/{ns}/external_wrench', f'/{ns}/robot_description',
                   '/tf', '/tf_static', '/diagnostics']
        client.send({'op': 'subscribe', 'subscriptions': [
            {'id': k, 'channelId': client.channels[t]['id']} for k, t in enumerate(watched)]})
        wait_until(lambda: set(view.relay.subscribed()) == set(watched) | set(latched), 10,
                   what='the view to subscribe what the client watches')
        wait_until(lambda: robot.joint_state_pub.get_subscription_count() >= 1
                   and robot.tf_pub.get_subscription_count() >= 1
                   and robot.wrench_pub.get_subscription_count() >= 1, 10,
                   what="the sim's standard publishers to match the view")
        # drive the sim in lockstep: a command per period, once the state it answers arrived
        periods = 40
        for k in range(periods):
            wait_until(lambda: k * 1_000_000 in states, 10, what=f'the state of period {k}')
            msg = RobotCommand()
            msg.header.stamp.nanosec = k * 1_000_000
            msg.force = [4.0, -3.0, 2.0]
            command.publish(msg)

        got = {topic: [] for topic in watched}

        def collect(kind, message):
            if kind == 'binary' and message[0] == 0x01:
                sub, _log_time = struct.unpack_from('<IQ', message, 1)
                got[watched[sub]].append(decoders[watched[sub]](message[13:]))
            # BEST_EFFORT: a joint state may be lost, so not waited for one by one
            return (all(got[t] for t in watched) and len(got[watched[0]]) > periods // 2) or None
        client.until(collect, timeout=30, what='each watched topic, most joint states')
    finally:
        client.close()
    # the joint states are the states, stamp by stamp (BEST_EFFORT: some may be missing)
    joints = got[f'/{ns}/joint_states']
    for m in joints:
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert list(m.name) == ['x', 'y', 'z']
        np.testing.assert_array_equal(m.position, states[stamp].position)
    for m in got[f'/{ns}/external_wrench']:
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        assert m.header.frame_id == f'{ns}/tip'
        f = m.wrench.force
        assert [f.x, f.y, f.z] == list(states[stamp].external_force)
    # TF: the pair's frames; the static ones place the robot where it stands
    assert {t.child_frame_id for m in got['/tf'] for t in m.transforms} == {
        f'{ns}/x_carriage', f'{ns}/y_carriage', f'{ns}/z_carriage'}
    statics = {t.child_frame_id: t for m in got['/tf_static'] for t in m.transforms}
    placed = statics[f'{ns}/base_link']
    assert placed.header.frame_id == 'world'
    t = placed.transform.translation
    assert [t.x, t.y, t.z] == base
    assert got[f'/{ns}/robot_description'][-1].data == prefixed(urdf_path().read_text(), ns + '/')
    assert any(s.name.startswith(f'{ns}/sim_robot') for m in got['/diagnostics'] for s in m.status)

    # a client that comes later gets the latched ones at once (the sims sent them long ago)
    late = FoxgloveClient(view.port)
    try:
        late.until(lambda kind, op: '/tf_static' in late.channels or None, what='the advertise')
        wanted = {0: f'/{ns}/robot_description', 1: '/tf_static'}
        late.send({'op': 'subscribe', 'subscriptions': [
            {'id': k, 'channelId': late.channels[t]['id']} for k, t in wanted.items()]})
        seen = {}

        def latched_ones(kind, message):
            if kind == 'binary' and message[0] == 0x01:
                sub, _ = struct.unpack_from('<IQ', message, 1)
                seen[wanted[sub]] = decoders[wanted[sub]](message[13:])
            return len(seen) == 2 or None
        late.until(latched_ones, what='the latched topics')
    finally:
        late.close()
    assert seen[f'/{ns}/robot_description'].data == prefixed(urdf_path().read_text(), ns + '/')
    assert {t.child_frame_id for t in seen['/tf_static'].transforms} == {f'{ns}/base_link',
                                                                          f'{ns}/tip'}
    # nobody watches any more: the live topics are unsubscribed, the sim builds no JointState
    wait_until(lambda: view.relay.subscribed() == latched, 10,
               what='the view to drop the unwatched subscriptions')
    wait_until(lambda: robot.joint_state_pub.get_subscription_count() == 0, 10,
               what='the sim to see no joint_states subscriber')
