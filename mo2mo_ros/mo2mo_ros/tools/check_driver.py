"""check-driver: attach to a running robot driver and report each point of docs/driver_contract.md.

    python -m mo2mo_ros.tools.check_driver --role follower [--namespace /follower]
        [--sync-mode lockstep|realtime] [--period 0.001] [--periods 300] [--timeout 10]
        [--world-frame world]

It plays the controller for a few hundred periods: answers each state on <ns>/state with a
gravity-compensating command on <ns>/command stamped with the state (a leader also gets a zero
hand wrench), then lifts the tool for a moment, then stops answering. Each point is printed PASS
or FAIL with what was measured; the exit status is 0 when all pass, 1 otherwise (2: bad usage).
main(argv) is callable from another program (a `mo2mo check-driver` verb).
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import sys
import threading
import time
import xml.etree.ElementTree as ElementTree

import numpy as np

from mo2mo_ros.core.control import CONTROL_PERIOD, GRAVITY
from mo2mo_ros.core.robot_model import joint_ranges

#: [kg] carried against gravity on z (config/bilateral_controller.yaml gravity_axis_mass)
GRAVITY_MASS = 0.3
#: [N] the lift over gravity compensation, on z: the sign check
LIFT_FORCE = 1.0
MAX_SPEED = 2.0          # [m/s] a plausible |velocity| of the brush robot
MAX_FORCE = 100.0        # [N] a plausible |external force| per axis
STANDARD_TOPICS = ('joint_states', 'external_wrench')


@dataclass
class Point:
    name: str
    ok: bool
    detail: str

    def line(self) -> str:
        return f'{"PASS" if self.ok else "FAIL"}  {self.name}: {self.detail}'


class Checker:
    """The controller's side of the contract, on its own rclpy context."""

    def __init__(self, role: str, namespace: str, sync_mode: str, period: float,
                 world_frame: str = 'world'):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from tf2_msgs.msg import TFMessage
        from mo2mo_msgs.msg import RobotCommand, RobotState
        from mo2mo_ros.nodes.common import CONTROL_QOS, LATCHED_QOS, TF_QOS, TF_STATIC_QOS
        self.role, self.sync_mode, self.period = role, sync_mode, period
        self.period_ns = int(round(period * 1e9))
        self.ns = '/' + namespace.strip('/')
        self.frame_prefix = self.ns.strip('/') + '/'   # its frames: <namespace>/<link>
        self.world_frame = world_frame
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('check_driver', context=self.context)
        self.RobotCommand, self.WrenchStamped = RobotCommand, WrenchStamped
        self.lock = threading.Lock()
        self.states = []          # (arrival monotonic, stamp_ns, frame_id, position, velocity, force)
        self.command_sent = {}    # stamp_ns -> monotonic when answered
        self.answering = False
        self.lift = False
        self.joint_states, self.wrenches, self.diagnostics = [], [], []
        self.descriptions, self.tf_static, self.tf = [], [], []   # tf: (arrival, transform)
        self.command_pub = self.node.create_publisher(RobotCommand, f'{self.ns}/command', CONTROL_QOS)
        self.hand_pub = (self.node.create_publisher(WrenchStamped, f'{self.ns}/hand_wrench',
                                                    CONTROL_QOS) if role == 'leader' else None)
        self.node.create_subscription(RobotState, f'{self.ns}/state', self.on_state, CONTROL_QOS)
        self.node.create_subscription(JointState, f'{self.ns}/joint_states',
                                      lambda m: self.joint_states.append(m), 1000)
        self.node.create_subscription(WrenchStamped, f'{self.ns}/external_wrench',
                                      lambda m: self.wrenches.append(m), 1000)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      lambda m: self.diagnostics.extend(m.status), 100)
        self.node.create_subscription(String, f'{self.ns}/robot_description',
                                      lambda m: self.descriptions.append(m.data), LATCHED_QOS)
        self.node.create_subscription(TFMessage, '/tf_static',
                                      lambda m: self.tf_static.extend(m.transforms), TF_STATIC_QOS)
        self.node.create_subscription(TFMessage, '/tf', self.on_tf, TF_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except (ExternalShutdownException, Exception):  # noqa: BLE001 - the context went down
            pass

    def on_tf(self, msg) -> None:
        now = time.monotonic()
        self.tf.extend((now, t) for t in msg.transforms
                       if t.child_frame_id.startswith(self.frame_prefix))

    def on_state(self, msg) -> None:
        now = time.monotonic()
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            self.states.append((now, stamp, msg.header.frame_id, np.array(msg.position),
                                np.array(msg.velocity), np.array(msg.external_force)))
            answering, lift = self.answering, self.lift
        if answering and (self.sync_mode == 'realtime' or stamp not in self.command_sent):
            self.answer(stamp, lift)

    def answer(self, stamp: int, lift: bool) -> None:
        command = self.RobotCommand()
        command.header.stamp.sec, command.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        command.force = [0.0, 0.0, GRAVITY_MASS * GRAVITY + (LIFT_FORCE if lift else 0.0)]
        if self.hand_pub is not None:
            hand = self.WrenchStamped()
            hand.header.stamp = command.header.stamp
            hand.header.frame_id = self.role
            self.hand_pub.publish(hand)
        self.command_sent.setdefault(stamp, time.monotonic())
        self.command_pub.publish(command)

    def wait(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.01)
        return predicate()

    def distinct(self):
        with self.lock:
            seen, rows = set(), []
            for row in self.states:
                if row[1] not in seen:
                    seen.add(row[1])
                    rows.append(row)
            return rows

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        self.thread.join(timeout=2.0)


def run_checks(checker: Checker, periods: int, timeout: float, max_latency: float) -> list[Point]:
    c = checker
    points = []
    first = c.wait(lambda: bool(c.states), timeout)
    points.append(Point('state published', first,
                        f'{c.ns}/state (mo2mo_msgs/RobotState, reliable) ' +
                        ('received' if first else f'nothing within {timeout:g} s')))
    if not first:
        return points
    with c.lock:
        c.answering = True
        last = c.states[-1][1]
    if c.sync_mode == 'lockstep':
        c.answer(last, False)   # the state that is waiting
    ran = c.wait(lambda: len(c.distinct()) >= periods, timeout + periods * 0.05)
    with c.lock:
        c.lift = True
    lifted_from = len(c.distinct())
    c.wait(lambda: len(c.distinct()) >= lifted_from + 100, timeout)
    with c.lock:
        c.lift = False
        c.answering = False
    rows = c.distinct()
    stamps = np.array([r[1] for r in rows], dtype=np.int64)
    points.append(Point('state advances with the commands', ran,
                        f'{len(rows)} distinct stamps (wanted {periods})'))
    steps = np.diff(stamps)
    frozen = len(rows) < 3
    points.append(Point('stamp not frozen', not frozen and bool(np.all(steps > 0)),
                        f'{len(rows)} distinct stamps, {int(np.sum(steps <= 0))} not increasing'))
    good = bool(len(steps)) and bool(np.all(steps == c.period_ns))
    points.append(Point('stamps advance by the control period', good,
                        f'steps {sorted(set((steps // 1000).tolist()))[:5]} us, period '
                        f'{c.period * 1e6:g} us' if len(steps) else 'no steps'))
    frames = {r[2] for r in rows}
    points.append(Point('frame_id is the role', frames == {c.role}, f'frame_id {sorted(frames)}'))
    p = np.array([r[3] for r in rows])
    v = np.array([r[4] for r in rows])
    f = np.array([r[5] for r in rows])
    finite = bool(np.isfinite(p).all() and np.isfinite(v).all() and np.isfinite(f).all())
    points.append(Point('values finite', finite, 'no NaN / inf' if finite else 'NaN or inf seen'))
    ranges = np.array(joint_ranges())
    inside = bool(finite and np.all(p >= ranges[:, 0] - 0.01) and np.all(p <= ranges[:, 1] + 0.01))
    points.append(Point('position in metres, within the joint ranges', inside,
                        f'x, y, z in [{p.min():.4g}, {p.max():.4g}] (ranges '
                        f'{ranges.round(3).tolist()} m)'))
    plausible = bool(finite and np.abs(v).max() <= MAX_SPEED and np.abs(f).max() <= MAX_FORCE)
    points.append(Point('velocity [m/s] and force [N] plausible', plausible,
                        f'|v| max {np.abs(v).max():.3g} m/s (<= {MAX_SPEED:g}), |f| max '
                        f'{np.abs(f).max():.3g} N (<= {MAX_FORCE:g})'))
    if len(rows) > 20 and finite:
        dt = np.diff(stamps) * 1e-9
        dt[dt <= 0] = np.nan
        difference = np.diff(p, axis=0) / dt[:, None]
        # the position's rate of change is the velocity (the same units): compare their size
        # over the run, robust to encoder counts and a backward difference's one-period lag
        moved = np.nanmean(np.abs(difference))
        reported = np.nanmean(np.abs(v[1:]))
        consistent = bool(moved == reported == 0 or (
            moved > 0 and 0.5 <= reported / moved <= 2.0))
        points.append(Point('velocity is d position / dt', consistent,
                            f'mean |dp/dt| {moved:.3g}, mean |velocity| {reported:.3g}'))
    lift_rows = rows[lifted_from:]
    if len(lift_rows) > 50:
        z0, z1 = lift_rows[0][3][2], lift_rows[-1][3][2]
        points.append(Point('+z force lifts (signs)', z1 > z0 + 1e-4,
                            f'z {z0 * 1e3:.2f} -> {z1 * 1e3:.2f} mm with {LIFT_FORCE:g} N over '
                            'gravity compensation'))
    with c.lock:
        latencies = [arrival - c.command_sent[prev] for (arrival, stamp, *_), prev in
                     zip(rows[1:], stamps[:-1]) if prev in c.command_sent]
    if c.sync_mode == 'lockstep' and latencies:
        # the median: a busy machine's scheduling delays make the tail, a late driver all of it
        p50, p99 = (float(np.percentile(latencies, q)) for q in (50, 99))
        points.append(Point('next state within max latency of its command', p50 <= max_latency,
                            f'command -> next state median {p50 * 1e3:.1f} ms (<= '
                            f'{max_latency * 1e3:g}: the hold_timeout), p99 {p99 * 1e3:.1f} ms'))
    elif c.sync_mode == 'realtime' and len(rows) > 10:
        arrivals = np.array([r[0] for r in rows])
        lag = arrivals - stamps * 1e-9
        drift = float(lag[-1] - lag[0])
        points.append(Point('real time: stamps keep up with the steady clock',
                            abs(drift) <= max_latency + 0.01 * (arrivals[-1] - arrivals[0]),
                            f'arrival - stamp drifted {drift * 1e3:.1f} ms over '
                            f'{arrivals[-1] - arrivals[0]:.2f} s'))
    # unanswered: lockstep re-announces its state; real time zeroes (not observable: skipped)
    if c.sync_mode == 'lockstep':
        with c.lock:
            count = len(c.states)
        time.sleep(0.2)
        with c.lock:
            again = c.states[count:]
        stalled = {r[1] for r in again}
        ok = len(again) >= 2 and len(stalled) == 1
        points.append(Point('unanswered: holds its period and re-announces it', ok,
                            f'{len(again)} states in 0.2 s without commands, stamps '
                            f'{sorted(s * 1e-9 for s in stalled)[:3]}'))
    standard = [m for m in c.joint_states
                if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec in set(stamps.tolist())]
    points.append(Point('joint_states with the state stamps (x, y, z)', bool(standard) and all(
        list(m.name) == ['x', 'y', 'z'] for m in standard),
        f'{len(standard)} of {len(c.joint_states)} JointState share a state stamp'))
    tip = f'{c.ns.strip("/")}/tip'
    frames = {m.header.frame_id for m in c.wrenches}
    points.append(Point('external_wrench in the tool frame', bool(c.wrenches) and frames == {tip},
                        f'{len(c.wrenches)} WrenchStamped, frame {sorted(frames)} (want {tip})'))
    # the contract says once a second: a check shorter than that waits for one (up to timeout)
    c.wait(lambda: any(s.hardware_id == c.role for s in list(c.diagnostics)), timeout)
    mine = [s for s in list(c.diagnostics) if s.hardware_id == c.role]
    points.append(Point('/diagnostics status for the robot', bool(mine),
                        f'{len(mine)} statuses with hardware_id {c.role!r}'))
    points.extend(tf_points(c, stamps, timeout))
    return points


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _links(description: str) -> set[str] | None:
    """The link names of a URDF, or None when it is not one."""
    try:
        root = ElementTree.fromstring(description)
    except ElementTree.ParseError:
        return None
    return {link.get('name') for link in root.iter('link')} if root.tag == 'robot' else None


def tf_points(c: Checker, stamps, timeout: float) -> list[Point]:
    """robot_description (latched), /tf_static placing <ns>/base_link under the world, /tf
    stamped like the states and advancing, and the frames on TF being the description's links."""
    points = []
    prefix, base = c.frame_prefix, c.frame_prefix + 'base_link'
    # latched: a late subscriber gets them at once; a driver without them waits out timeout
    c.wait(lambda: c.descriptions and any(t.child_frame_id == base for t in list(c.tf_static)),
           timeout)
    links = _links(c.descriptions[-1]) if c.descriptions else None
    points.append(Point('robot_description published (latched URDF)', bool(links),
                        f'{c.ns}/robot_description: ' + (
                            'nothing (transient_local, depth 1)' if not c.descriptions else
                            'not a URDF' if links is None else f'{len(links)} links')))
    placed = [t for t in list(c.tf_static) if t.child_frame_id == base]
    points.append(Point(f'/tf_static places {base} under {c.world_frame}', bool(placed) and all(
        t.header.frame_id == c.world_frame for t in placed),
        ', '.join(f'{t.header.frame_id} -> {base} at ({t.transform.translation.x:.3g}, '
                  f'{t.transform.translation.y:.3g}, {t.transform.translation.z:.3g}) m'
                  for t in placed[-1:]) or f'no transform to {base} (latched)'))
    moving = list(c.tf)
    tf_stamps = [_stamp_ns(t.header) for _, t in moving]
    # judged over the states seen (a real-time driver's first /tf may precede the first state)
    seen = [s for s in tf_stamps if len(stamps) and stamps[0] <= s <= stamps[-1]]
    distinct = sorted(set(seen))
    state_stamps = set(stamps.tolist())
    foreign = [s for s in distinct if s not in state_stamps]
    in_order = all(b >= a for a, b in zip(tf_stamps, tf_stamps[1:]))
    points.append(Point('/tf joint frames stamped like the states, advancing',
                        len(distinct) >= 2 and not foreign and in_order,
                        f'{len(moving)} transforms of {prefix}*, {len(distinct)} distinct stamps '
                        f'among the states\', {len(foreign)} not a state stamp'
                        + ('' if in_order else ', going back')))
    frames = {t.child_frame_id for t in list(c.tf_static) + [t for _, t in moving]
              if t.child_frame_id.startswith(prefix)}
    want = None if links is None else {
        link if link.startswith(prefix) else prefix + link for link in links}
    missing = sorted((want or set()) - frames)
    points.append(Point("TF frames are robot_description's links, namespaced",
                        want is not None and frames == want,
                        f'TF {sorted(frames)}' + (f'; links without a transform {missing}'
                                                   if missing else '') + (
                            f'; not links {sorted(frames - want)}' if want and frames - want
                            else '')))
    return points


def default_period() -> float:
    """control_period of config/control_period.yaml (the loop's one period), else the default."""
    import yaml
    from mo2mo_ros.core import paths
    path = paths.config_dir() / 'control_period.yaml'
    try:
        return float(yaml.safe_load(path.read_text())['/**']['ros__parameters']['control_period'])
    except (OSError, KeyError, TypeError, ValueError):
        return CONTROL_PERIOD


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='check-driver', description=__doc__.split('\n\n')[0])
    parser.add_argument('--role', required=True, choices=('leader', 'follower'))
    parser.add_argument('--namespace', default=None, help='the driver\'s namespace (default /ROLE)')
    parser.add_argument('--sync-mode', default='lockstep', choices=('lockstep', 'realtime'))
    parser.add_argument('--period', type=float, default=None,
                        help='control period [s] (default: config/control_period.yaml)')
    parser.add_argument('--periods', type=int, default=300, help='periods to drive (default 300)')
    parser.add_argument('--timeout', type=float, default=10.0, help='[s] for the first state')
    parser.add_argument('--world-frame', default='world',
                        help='the parent of <namespace>/base_link on /tf_static (default world)')
    parser.add_argument('--max-latency', type=float, default=0.05,
                        help='[s] lockstep: command -> next state, median (default 0.05, the '
                             "controller's hold_timeout)")
    options = parser.parse_args(argv)
    checker = Checker(options.role, options.namespace or f'/{options.role}', options.sync_mode,
                      options.period or default_period(), options.world_frame)
    try:
        points = run_checks(checker, options.periods, options.timeout, options.max_latency)
    finally:
        checker.close()
    for point in points:
        print(point.line(), flush=True)
    failed = [p for p in points if not p.ok]
    print(f'{len(points) - len(failed)} of {len(points)} points pass'
          + (f'; FAILED: {", ".join(p.name for p in failed)}' if failed else ''), flush=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
