"""check-driver: attach to a running robot driver and report each point of docs/driver_contract.md.

    mo2mo check-driver --role follower [--namespace /follower]
        [--sync-mode lockstep|realtime] [--period 0.001] [--periods 300] [--timeout 10]
        [--world-frame world] [--max-latency 0.05] [--no-probe] [--max-duration 120]
    (or python -m mo2mo_ros.tools.check_driver ...)

It plays the controller: answers each state on <ns>/state with a command on <ns>/command stamped
with the state (a leader also gets a hand wrench), first holding the robot against gravity for
--periods periods, then a probe of known pushes whose answer the robot's URDF predicts (its
robot_description, else the installed one): the robot must be free to move, it travels a few
millimetres per axis, the follower presses 2 N on its paper, and each axis goes to its nearest
end stop at 0.15 m/s (--no-probe skips it; signs, units, axes and offsets are then unchecked).
Then it stops answering. Each point is printed PASS or FAIL with what was measured and, on a
FAIL, the lie it points to; the exit status is 0 when all pass, 1 otherwise (2: bad usage).
main(argv) is callable from another program (the `mo2mo check-driver` verb).

What the probe measures, against the URDF's axes (mass moved, damping, friction, limits):
  * a push of m a + friction on one axis moves that axis, positive, and no other (axis order,
    position sign), its displacement the URDF model's for a mass within the axes' separation
    (axis identity: the tolerance is the square root of the closest ratio of two axes' masses,
    so a swapped axis cannot pass), with no lag between the stamp and the reading (lockstep: a
    state's reading is of its stamp: at most one period);
  * velocity against the position's difference, signed (sign, units);
  * force against a known one: the follower pressed on its paper reads +P on z (the URDF's
    friction and 10 % for the gravity compensation), the leader reads the hand wrench it is sent;
    a factor of -1, 1000 or 1/9.81 is named (sign, mN, kgf);
  * each axis's reading at its end stop against the URDF's limit (offsets; --stop-tolerance).
Timing: lockstep, the command -> next state latency (median and tail: the share of states later
than --max-latency) is judged beside the checker's own DDS echo, a round trip it times at the
same moments through the same middleware: what the busy machine adds shows in both, what the
driver adds only in its own; the follower's state stamps are compared with its /clock.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import os
import sys
import threading
import time
import xml.etree.ElementTree as ElementTree

import numpy as np

from mo2mo_ros.control.law import GRAVITY
from mo2mo_ros.core.motion import CONTROL_PERIOD

AXES = ('x', 'y', 'z')
MAX_SPEED = 2.0          # [m/s] a plausible |velocity| of the brush robot
MAX_FORCE = 100.0        # [N] a plausible |external force| per axis
STANDARD_TOPICS = ('joint_states', 'external_wrench')
#: probe: each axis pushed with m a + friction for PUSH_PERIODS, braked as long, then held
PUSH_ACCEL = 4.0         # [m/s^2]: 0.1 m/s and 1.25 mm after 25 ms
PUSH_PERIODS = 25
REST_PERIODS = 40
MAX_LAG_PERIODS = 50     # the longest lag between stamp and reading the fit looks for
#: [N] the follower's press on its paper, and the leader's hand wrench (distinct per axis)
PRESS_FORCE = 2.0
HAND_PROBE = (1.0, -0.6, 0.8)
HAND_PERIODS = 60
PRESS_PERIODS = 100
#: [m/s] speed of the approach to the end stops and of the follower's descent to its paper
APPROACH_SPEED = 0.15
BOOST_PERIODS = 10
STOPPED_PERIODS = 20     # an axis is at rest when it moved under STOPPED_MOTION in as many
STOPPED_MOTION = 20e-6   # [m]
#: share of the states allowed past --max-latency beyond the checker's own echo's share
TAIL_ALLOWANCE = 0.01


@dataclass
class Point:
    name: str
    ok: bool
    detail: str

    def line(self) -> str:
        return f'{"PASS" if self.ok else "FAIL"}  {self.name}: {self.detail}'


@dataclass(frozen=True)
class Axis:
    """One prismatic joint of the URDF, as the probe needs it."""
    name: str
    mass: float        # [kg] of everything the joint moves (its child link's subtree)
    damping: float     # [N s/m]
    friction: float    # [N] (Coulomb)
    lower: float       # [m]
    upper: float       # [m]


def robot_axes(description: str) -> list[Axis]:
    """The axes x, y, z of a URDF: ValueError naming what is missing or wrong."""
    root = ElementTree.fromstring(description)
    masses = {}
    for link in root.iter('link'):
        mass = link.find('inertial/mass')
        masses[link.get('name')] = float(mass.get('value')) if mass is not None else 0.0
    children: dict[str, list[str]] = {}
    joints = {}
    for joint in root.iter('joint'):
        parent, child = joint.find('parent').get('link'), joint.find('child').get('link')
        children.setdefault(parent, []).append(child)
        joints[joint.get('name').rsplit('/', 1)[-1]] = joint

    def subtree(link: str) -> float:
        return masses.get(link, 0.0) + sum(subtree(c) for c in children.get(link, ()))

    axes = []
    for index, name in enumerate(AXES):
        joint = joints.get(name)
        if joint is None or joint.get('type') != 'prismatic':
            raise ValueError(f'the URDF has no prismatic joint {name!r} (joints {sorted(joints)})')
        axis = np.array([float(v) for v in (joint.find('axis').get('xyz')).split()])
        if int(np.argmax(np.abs(axis))) != index or axis[index] <= 0:
            raise ValueError(f'URDF joint {name} moves along {axis.tolist()}, not +{name}')
        limit, dynamics = joint.find('limit'), joint.find('dynamics')
        axes.append(Axis(name, subtree(joint.find('child').get('link')),
                         float(dynamics.get('damping', 0.0)) if dynamics is not None else 0.0,
                         float(dynamics.get('friction', 0.0)) if dynamics is not None else 0.0,
                         float(limit.get('lower')), float(limit.get('upper'))))
    return axes


def mass_tolerance(axes: list[Axis]) -> float:
    """The factor an axis's apparent mass may differ from the URDF's: the square root of the
    closest ratio of two axes' masses, so that no axis passes for another (at most 2)."""
    masses = sorted(a.mass for a in axes)
    ratios = [b / a for a, b in zip(masses, masses[1:]) if a > 0 and b / a > 1.0001]
    return min(2.0, math.sqrt(min(ratios))) if ratios else 2.0


def simulate_axis(axis: Axis, forces, period: float, scales, substeps: int = 10) -> np.ndarray:
    """[len(scales), len(forces) + 1] displacement at each period's end of the URDF's 1-DOF axis
    (mass x scale, damping, Coulomb friction) from rest, under forces[k] over period k."""
    scales = np.asarray(scales, float)
    m = axis.mass * scales
    x, v = np.zeros(len(m)), np.zeros(len(m))
    dt = period / substeps
    out = [x.copy()]
    for force in forces:
        for _ in range(substeps):
            # semi-implicit: the friction never reverses the motion within a step
            moving = np.abs(v) > 1e-9
            drive = force - axis.damping * v
            friction = np.where(moving, -axis.friction * np.sign(v),
                                -np.clip(drive, -axis.friction, axis.friction))
            v_new = v + dt * (drive + friction) / m
            v_new = np.where(moving & (np.sign(v_new) != np.sign(v)), 0.0, v_new)
            x = x + dt * v_new
            v = v_new
        out.append(x.copy())
    return np.array(out).T


def unit_hint(ratio: float) -> str:
    """What a measured / expected ratio far from 1 points to (sign, milli, kilo, kgf)."""
    if not math.isfinite(ratio) or ratio == 0:
        return 'no response'
    words = ['the sign is flipped'] if ratio < 0 else []
    size = abs(ratio)
    for factor, what in ((1e3, 'x1000: milli-units (mN, mm/s)?'), (1e-3, 'x0.001: kilo-units?'),
                         (1 / 9.80665, 'x1/9.81: kgf, not N?'), (9.80665, 'x9.81: N as kgf?')):
        if abs(math.log(size / factor)) < math.log(1.5):
            words.append(what)
    if not words and abs(math.log(size)) > math.log(1.5):
        words.append(f'x{size:.3g}: a scale error')
    return '; '.join(words)


class Program:
    """The controller's commands, state by state (ROS-free): hold, then the probe. feed(row) with
    each new state (stamp_ns, position, velocity, force) returns (force, hand force) to answer it;
    `done` once the program is over; marks and rows are what the analysis reads."""

    def __init__(self, role: str, axes: list[Axis], period: float, warm_periods: int,
                 probe: bool = True, max_duration: float = 120.0):
        self.role, self.axes, self.period = role, axes, period
        self.gravity = np.array([0.0, 0.0, axes[2].mass * GRAVITY])
        self.warm_periods, self.probe = warm_periods, probe
        self.deadline = time.monotonic() + max_duration
        self.max_duration = max_duration
        self.rows: list[tuple] = []
        self.forces: list[np.ndarray] = []   # the command answering each row
        self.marks: dict = {}
        self.cut_short = False
        self.done = False
        self._steps = self._program()
        next(self._steps)

    def feed(self, row):
        self.rows.append(row)
        if self.done:
            self.forces.append(self.gravity)
            return self.gravity, np.zeros(3)
        try:
            force, hand = self._steps.send(row)
        except StopIteration:
            self.done = True
            force, hand = self.gravity, np.zeros(3)
        self.forces.append(np.asarray(force, float))
        return np.asarray(force, float), np.asarray(hand, float)

    def _index(self) -> int:
        return len(self.rows) - 1

    def _late(self) -> bool:
        if time.monotonic() > self.deadline:
            self.cut_short = True
        return self.cut_short

    def _program(self):
        hold, no_hand = self.gravity, np.zeros(3)
        yield
        for _ in range(self.warm_periods):
            yield hold, no_hand
        self.marks['warm'] = (0, self._index())
        if not self.probe:
            return
        for i, axis in enumerate(self.axes):
            push = np.zeros(3)
            push[i] = axis.mass * PUSH_ACCEL + axis.friction
            self.marks[f'push {axis.name}'] = (self._index(), push[i])
            for force in [push] * PUSH_PERIODS + [-push] * PUSH_PERIODS + [0 * push] * REST_PERIODS:
                yield hold + force, no_hand
            if self._late():
                return
        if self.role == 'leader':
            hand = np.array(HAND_PROBE)
            start = self._index()
            for _ in range(HAND_PERIODS):   # the actuators hold against the hand
                yield hold - hand, hand
            self.marks['hand'] = (start, self._index())
        else:
            yield from self._press()
        if self._late():
            return
        yield from self._end_stops()

    def _approach(self, i: int, direction: float):
        """Force on axis i: boost to APPROACH_SPEED, then what holds that speed (the URDF's
        damping and friction): feed-forward only, so a lying velocity cannot drive it."""
        axis = self.axes[i]
        boost = axis.mass * APPROACH_SPEED / (BOOST_PERIODS * self.period)
        cruise = axis.friction + axis.damping * APPROACH_SPEED
        return [direction * (boost + cruise)] * BOOST_PERIODS, direction * cruise

    def _stopped(self, i: int, since: int) -> bool:
        k = self._index()
        if k - since < BOOST_PERIODS + STOPPED_PERIODS:
            return False
        return abs(self.rows[k][1][i] - self.rows[k - STOPPED_PERIODS][1][i]) < STOPPED_MOTION

    def _press(self):
        """Follower: down to the paper at APPROACH_SPEED, then press PRESS_FORCE."""
        hold, no_hand = self.gravity, np.zeros(3)
        z = self.axes[2]
        boost, cruise = self._approach(2, -1.0)
        start = self._index()
        limit = int(((z.upper - z.lower) / APPROACH_SPEED + 0.3) / self.period)
        for k in range(limit):
            force = boost[k] if k < len(boost) else cruise
            yield hold + [0.0, 0.0, force], no_hand
            if self._stopped(2, start):
                break
        self.marks['descent'] = (start, self._index(), self._stopped(2, start))
        ramp = 30
        for k in range(ramp):
            yield hold + [0.0, 0.0, cruise + (k + 1) / ramp * (-PRESS_FORCE - cruise)], no_hand
        for _ in range(PRESS_PERIODS):
            yield hold + [0.0, 0.0, -PRESS_FORCE], no_hand
        self.marks['press'] = (self.marks['descent'][0], self._index())

    def _end_stops(self):
        """Every axis to its nearest end stop at once (the follower's z up: its paper is below)."""
        no_hand = np.zeros(3)
        start = self._index()
        position = self.rows[start][1]
        directions, plans, periods = [], [], []
        for i, axis in enumerate(self.axes):
            up = (i == 2 and self.role == 'follower') or position[i] >= (axis.lower + axis.upper) / 2
            directions.append(1.0 if up else -1.0)
            plans.append(self._approach(i, directions[-1]))
            periods.append(int(((axis.upper - axis.lower) / APPROACH_SPEED + 0.3) / self.period))
        stopped_at = [None] * 3      # index where each axis came to rest
        readings = [None] * 3
        k = 0
        while True:
            force = self.gravity.copy()
            for i in range(3):
                boost, cruise = plans[i]
                if readings[i] is not None:
                    continue      # read: rests
                force[i] += boost[k] if k < len(boost) else cruise
            yield force, no_hand
            k += 1
            now = self._index()
            for i in range(3):
                if readings[i] is not None:
                    continue
                if stopped_at[i] is None and (self._stopped(i, start) or k >= periods[i]):
                    stopped_at[i] = now
                elif stopped_at[i] is not None and now - stopped_at[i] >= STOPPED_PERIODS:
                    rest = [r[1][i] for r in self.rows[stopped_at[i]:now + 1]]
                    readings[i] = (float(np.mean(rest)), k < periods[i])
            if all(r is not None for r in readings) or self._late():
                break
        self.marks['end stops'] = (start, self._index(), directions, readings)


def _rows_arrays(rows):
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    p = np.array([r[1] for r in rows], float).reshape(-1, 3)
    v = np.array([r[2] for r in rows], float).reshape(-1, 3)
    f = np.array([r[3] for r in rows], float).reshape(-1, 3)
    return stamps, p, v, f


def contact_ratio(program: Program, start: int, end: int, block: int = 10) -> tuple[float, float]:
    """(z force read / the contact force on z that Newton's law gives, the largest of the
    latter [N]) over rows start..end: in blocks of `block` periods, the external impulse is the
    URDF mass's change of momentum less the commands', gravity's, damping's and friction's."""
    z = program.axes[2]
    period = program.period
    stamps, p, _, f = _rows_arrays(program.rows[start:end + 2])
    u = np.array([force[2] for force in program.forces[start:end + 2]])
    pz, fz = p[:, 2], f[:, 2]
    v = np.gradient(pz, period)            # central differences of the position
    measured, predicted = [], []
    for a in range(1, len(pz) - block - 1, block):
        b = a + block
        segment = slice(a, b)
        v_mid = (pz[a + 1:b + 1] - pz[a:b]) / period   # over each period
        known = np.sum(u[segment] - z.mass * GRAVITY - z.damping * v_mid
                       - z.friction * np.sign(v_mid)) * period
        predicted.append(z.mass * (v[b] - v[a]) - known)
        measured.append(np.sum((fz[a:b] + fz[a + 1:b + 1]) / 2) * period)
    measured, predicted = np.array(measured), np.array(predicted)
    if not len(predicted) or not np.dot(predicted, predicted) > 0:
        return math.nan, 0.0
    return (float(np.dot(measured, predicted) / np.dot(predicted, predicted)),
            float(np.max(np.abs(predicted)) / (block * period)))


def probe_points(program: Program, sync_mode: str, max_latency: float,
                 stop_tolerance: float) -> list[Point]:
    """The probe's points (ROS-free): what the pushes, the force and the end stops showed."""
    points = []
    axes, period, marks = program.axes, program.period, program.marks
    stamps, p, v, f = _rows_arrays(program.rows)
    pushes = [marks.get(f'push {a.name}') for a in axes]
    complete = 'end stops' in marks and not program.cut_short
    points.append(Point('probe completed', complete, (
        f'{len(program.rows)} periods: pushes, ' + ('hand wrench' if program.role == 'leader'
                                                     else 'press on the paper') + ', end stops')
        if complete else (f'cut short after {program.max_duration:g} s (--max-duration) at '
                          f'{len(program.rows)} periods, {len(program.rows) / program.max_duration:.0f}'
                          ' periods/s: the driver is too slow for the probe'
                          if program.cut_short else f'ended after {len(program.rows)} periods')))
    window = 2 * PUSH_PERIODS + REST_PERIODS
    tolerance = mass_tolerance(axes)
    order, masses, lags, problems = [], [], [], []
    order_ok = mass_ok = lag_ok = bool(pushes[0])
    max_lag = 2 if sync_mode == 'lockstep' else max(1, int(round(max_latency / period)))
    for i, (axis, mark) in enumerate(zip(axes, pushes)):
        if mark is None or mark[0] + window >= len(p):
            order_ok = mass_ok = lag_ok = False
            break
        start, force = mark
        moved = p[start:start + window + 1] - p[start]
        peak = np.abs(moved).max(axis=0)
        biggest = int(np.argmax(peak))
        signed = moved[int(np.argmax(np.abs(moved[:, i]))), i]
        expected = simulate_axis(axis, [force] * PUSH_PERIODS + [-force] * PUSH_PERIODS
                                 + [0.0] * REST_PERIODS, period, [1.0])[0]
        if biggest != i:
            order_ok = False
            problems.append(f'a push on {axis.name} moved {AXES[biggest]} '
                            f'({peak[biggest] * 1e3:.3g} mm, {axis.name} {peak[i] * 1e3:.3g} mm): '
                            f'{axis.name} and {AXES[biggest]} swapped?')
        elif signed <= 0:
            order_ok = False
            problems.append(f'+{force:.3g} N on {axis.name} moved it {signed * 1e3:.3g} mm: the '
                            'position sign is flipped?')
        else:
            cross = [j for j in range(3) if j != i and peak[j] > 0.2 * peak[i]]
            if cross:
                order_ok = False
                problems.append(f'a push on {axis.name} also moved '
                                f'{", ".join(AXES[j] for j in cross)} by more than 20 %')
        order.append(f'{axis.name} {signed * 1e3:+.3g} mm (model {expected.max() * 1e3:.3g})')
        # the mass scale and the lag that fit the moved axis (biggest: a swapped axis is judged
        # where it shows), least squares over the window
        d = moved[:, biggest] * (1 if signed > 0 or biggest != i else -1)
        scales = np.geomspace(0.25, 4.0, 97)
        model = simulate_axis(axis, [force] * PUSH_PERIODS + [-force] * PUSH_PERIODS
                              + [0.0] * (REST_PERIODS + MAX_LAG_PERIODS), period, scales)
        best = (np.inf, 1.0, 0)
        for lag in range(MAX_LAG_PERIODS + 1):
            shifted = np.concatenate([np.zeros((len(scales), lag)),
                                      model[:, :window + 1 - lag]], axis=1)
            error = ((shifted - d) ** 2).sum(axis=1)
            j = int(np.argmin(error))
            if error[j] < best[0]:
                best = (error[j], scales[j], lag)
        _, scale, lag = best
        lags.append(lag)
        masses.append(f'{axis.name} {axis.mass * scale:.3g} kg (URDF {axis.mass:.3g})')
        if not 1 / tolerance <= scale <= tolerance:
            mass_ok = False
            like = min(axes, key=lambda a: abs(math.log(axis.mass * scale / a.mass)))
            problems.append(f'{axis.name} answers like a {axis.mass * scale:.3g} kg axis, the URDF '
                            f'moves {axis.mass:.3g} kg' + (
                                f': it is {like.name} (axes swapped?)' if like is not axis else
                                ': the force or position scale is wrong'))
        if lag > max_lag:
            lag_ok = False
    points.append(Point('a push on each axis moves that axis, positive (order, signs)', order_ok,
                        ', '.join(order) + ''.join(f'; {m}' for m in problems
                                                  if 'moved' in m or 'also' in m)
                        if order else 'no push measured'))
    points.append(Point(f'each axis moves its URDF mass within x{tolerance:.3g} (axis identity)',
                        mass_ok, ', '.join(masses) + ''.join(
                            f'; {m}' for m in problems if 'answers like' in m)
                        if masses else 'no push measured'))
    points.append(Point('readings are of their stamps (push -> response lag)', lag_ok,
                        (f'lag {lags} periods (x, y, z; at most {max_lag})' + (
                            '' if lag_ok else f': the readings are {max(lags) * period * 1e3:.3g} '
                            'ms older than their stamps (stale readings, or stamps late)'))
                        if lags else 'no push measured'))
    # velocity against the position's backward difference, signed, over the probe's motion
    if len(stamps) > 20:
        dt = np.diff(stamps) * 1e-9
        dt[dt <= 0] = np.nan
        difference = np.diff(p, axis=0) / dt[:, None]
        good = np.isfinite(difference).all(axis=1) & np.isfinite(v[1:]).all(axis=1)
        a, b = difference[good].ravel(), v[1:][good].ravel()
        moved = float(np.sqrt(np.mean(a ** 2))) if len(a) else 0.0
        ratio = float(np.dot(a, b) / np.dot(a, a)) if moved > 0 else math.nan
        ok = moved > 0 and 0.5 <= ratio <= 2.0
        points.append(Point('velocity is d position / dt', ok,
                            f'velocity = {ratio:.3g} x dp/dt (signed fit, rms dp/dt '
                            f'{moved:.3g} m/s)' + ('' if ok else f': {unit_hint(ratio)}')))
    if program.role == 'leader' and 'hand' in marks:
        start, end = marks['hand']
        reading = f[max(start + 1, end - 40):end + 1].mean(axis=0)
        want = np.array(HAND_PROBE)
        ok = bool(np.all(np.abs(reading - want) <= 0.05 + 0.1 * np.abs(want)))
        hint = ''
        if not ok:
            if np.all(np.abs(reading - want[[1, 0, 2]]) <= 0.05 + 0.1 * np.abs(want)):
                hint = ': the hand force with x and y swapped'
            else:
                ratio = float(np.dot(reading, want) / np.dot(want, want))
                hint = f': {unit_hint(ratio)}'
        points.append(Point('external_force reads the hand wrench it is sent [N] (units, signs)',
                            ok, f'hand {list(want)} N read {np.round(reading, 3).tolist()}' + hint))
    elif 'press' in marks:
        start, end = marks['press']
        ratio, peak = contact_ratio(program, start, end)
        tol = mass_tolerance(axes)
        ok = bool(1 / tol <= ratio <= tol and marks['descent'][2])
        points.append(Point('external_force reads the contact force [N] (units, signs)', ok,
                            f'on the paper: z force read = {ratio:.3g} x the force Newton\'s law '
                            f'gives from the URDF and the commands (want 1 within x{tol:.3g}, the '
                            f'mass tolerance; up to {peak:.3g} N)' + (
                                '' if marks['descent'][2] else
                                '; z did not come to rest on the paper') +
                            ('' if ok else f': {unit_hint(ratio)}')))
    if 'end stops' in marks:
        _, _, directions, readings = marks['end stops']
        ok, parts = True, []
        for axis, direction, reading in zip(axes, directions, readings):
            limit = axis.upper if direction > 0 else axis.lower
            side = 'upper' if direction > 0 else 'lower'
            if reading is None:
                ok = False
                parts.append(f'{axis.name} not read')
                continue
            at, reached = reading
            offset = at - limit
            good = reached and abs(offset) <= stop_tolerance
            ok &= good
            parts.append(f'{axis.name} {at * 1e3:.1f} mm at its {side} stop (URDF {limit * 1e3:.1f})'
                         + ('' if reached else ' without coming to rest') +
                         ('' if good or not reached else f': an offset of {offset * 1e3:+.1f} mm'))
        points.append(Point(f'positions at the end stops are the URDF limits within '
                            f'{stop_tolerance * 1e3:g} mm (offsets)', ok, ', '.join(parts)))
    return points


def latency_point(latencies, echoes, max_latency: float, period: float, late_indices) -> Point:
    """Lockstep command -> next state, judged beside the checker's own DDS echo timed at the
    same moments: a busy machine delays both, a late driver only its own."""
    d, e = np.asarray(latencies, float), np.asarray(echoes, float)
    p50, p99 = (float(np.percentile(d, q)) for q in (50, 99))
    late = float(np.mean(d > max_latency))
    if len(e):
        e50, e99 = (float(np.percentile(e, q)) for q in (50, 99))
        e_late = float(np.mean(e > max_latency))
    else:
        e50 = e99 = e_late = 0.0
    ok = p50 <= max_latency + e50 and late <= e_late + TAIL_ALLOWANCE
    pattern = ''
    if not ok and len(late_indices) >= 3:
        stride = int(np.gcd.reduce(np.diff(late_indices)))
        if stride > 1:
            pattern = f', every {stride}th state'
    return Point('next state within max latency of its command', ok,
                 f'command -> next state median {p50 * 1e3:.1f} ms, p99 {p99 * 1e3:.1f} ms '
                 f'({p99 / period:.0f} periods), {late * 100:.1f} % later than {max_latency * 1e3:g} '
                 f'ms (the hold_timeout){pattern}; the checker\'s own echo beside it: median '
                 f'{e50 * 1e3:.1f} ms, p99 {e99 * 1e3:.1f} ms, {e_late * 100:.1f} % later (the '
                 f'machine\'s share; allowed: median + {max_latency * 1e3:g} ms, '
                 f'{TAIL_ALLOWANCE * 100:g} % more late)')


class Checker:
    """The controller's side of the contract, on its own rclpy context; its DDS echo (the
    machine's own round trip, for the latency) on another."""

    def __init__(self, role: str, namespace: str, sync_mode: str, period: float,
                 world_frame: str = 'world'):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rosgraph_msgs.msg import Clock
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
        self.program: Program | None = None
        self.contexts, self.executors, self.nodes, self.threads = [], [], [], []
        for name in ('check_driver', 'check_driver_echo'):
            context = Context()
            rclpy.init(context=context)
            self.contexts.append(context)
            self.nodes.append(Node(name, context=context))
            self.executors.append(SingleThreadedExecutor(context=context))
            self.executors[-1].add_node(self.nodes[-1])
        self.node, echo = self.nodes
        self.RobotCommand, self.RobotState, self.WrenchStamped = (RobotCommand, RobotState,
                                                                  WrenchStamped)
        self.lock = threading.Lock()
        self.states = []          # (arrival monotonic, stamp_ns, frame_id, position, velocity, force)
        self.command_sent = {}    # stamp_ns -> monotonic when answered
        self.commands = {}        # stamp_ns -> (force, hand) it was answered with
        self.ping_sent, self.echoes = {}, []
        self.answering = False
        self.joint_states, self.wrenches, self.diagnostics, self.clock = [], [], [], []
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
        self.node.create_subscription(Clock, '/clock', lambda m: self.clock.append(
            m.clock.sec * 1_000_000_000 + m.clock.nanosec), CONTROL_QOS)
        # the echo: the same message types, QoS and middleware as the driver's round trip
        topic = f'/_check_driver_{os.getpid()}'
        self.ping_pub = self.node.create_publisher(RobotCommand, f'{topic}/ping', CONTROL_QOS)
        self.node.create_subscription(RobotState, f'{topic}/pong', self.on_pong, CONTROL_QOS)
        pong_pub = echo.create_publisher(RobotState, f'{topic}/pong', CONTROL_QOS)

        def on_ping(msg):
            pong = RobotState()
            pong.header.stamp = msg.header.stamp
            pong_pub.publish(pong)
        echo.create_subscription(RobotCommand, f'{topic}/ping', on_ping, CONTROL_QOS)
        for context, executor in zip(self.contexts, self.executors):
            self.threads.append(threading.Thread(target=self._spin, args=(context, executor),
                                                 daemon=True))
            self.threads[-1].start()

    @staticmethod
    def _spin(context, executor) -> None:
        from rclpy.executors import ExternalShutdownException
        try:
            while context.ok():
                executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass
        except Exception:  # noqa: BLE001 - the context went down, or a bug: say which
            if context.ok():
                import traceback
                traceback.print_exc()

    def on_tf(self, msg) -> None:
        now = time.monotonic()
        self.tf.extend((now, t) for t in msg.transforms
                       if t.child_frame_id.startswith(self.frame_prefix))

    def on_pong(self, msg) -> None:
        now = time.monotonic()
        sent = self.ping_sent.get(_stamp_ns(msg.header))
        if sent is not None:
            self.echoes.append(now - sent)

    def on_state(self, msg) -> None:
        now = time.monotonic()
        stamp = _stamp_ns(msg.header)
        row = (now, stamp, msg.header.frame_id, np.array(msg.position),
               np.array(msg.velocity), np.array(msg.external_force))
        with self.lock:
            self.states.append(row)
            answering = self.answering
        if answering:
            self.answer(row)

    def answer(self, row) -> None:
        """Answer a state: a new stamp gets the program's next command, a re-announced one (its
        command was lost) the command it got."""
        stamp = row[1]
        if stamp in self.commands and self.sync_mode == 'lockstep':
            force, hand = self.commands[stamp]
        else:
            force, hand = self.program.feed((stamp, row[3], row[4], row[5]))
            if self.program.done:
                with self.lock:
                    self.answering = False
            self.commands[stamp] = (force, hand)
        command = self.RobotCommand()
        command.header.stamp.sec, command.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        command.force = [float(v) for v in force]
        if self.hand_pub is not None:
            wrench = self.WrenchStamped()
            wrench.header.stamp = command.header.stamp
            wrench.header.frame_id = self.role
            wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.force.z = (
                float(v) for v in hand)
            self.hand_pub.publish(wrench)
        first = stamp not in self.command_sent
        self.command_sent.setdefault(stamp, time.monotonic())
        self.command_pub.publish(command)
        if first:
            ping = self.RobotCommand()
            ping.header.stamp = command.header.stamp
            self.ping_sent[stamp] = time.monotonic()
            self.ping_pub.publish(ping)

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

    def description(self, timeout: float) -> tuple[str, str]:
        """(the URDF the probe models, where it came from): the driver's robot_description,
        else the installed one."""
        self.wait(lambda: bool(self.descriptions), timeout)
        if self.descriptions and _links(self.descriptions[-1]):
            return self.descriptions[-1], f'{self.ns}/robot_description'
        from mo2mo_ros.core.paths import urdf_path
        path = urdf_path()
        return path.read_text(), str(path)

    def close(self) -> None:
        for executor, node, context in zip(self.executors, self.nodes, self.contexts):
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            context.try_shutdown()
        for thread in self.threads:
            thread.join(timeout=2.0)


def run_checks(checker: Checker, periods: int, timeout: float, max_latency: float,
               probe: bool = True, max_duration: float = 120.0,
               stop_tolerance: float = 0.003) -> list[Point]:
    c = checker
    points = []
    first = c.wait(lambda: bool(c.states), timeout)
    points.append(Point('state published', first,
                        f'{c.ns}/state (mo2mo_msgs/RobotState, reliable) ' +
                        ('received' if first else f'nothing within {timeout:g} s')))
    if not first:
        return points
    description, source = c.description(min(timeout, 2.0))
    try:
        axes = robot_axes(description)
    except (ElementTree.ParseError, ValueError, AttributeError, TypeError) as error:
        points.append(Point('the URDF models the axes x, y, z', False, f'{source}: {error}'))
        return points
    c.program = Program(c.role, axes, c.period, periods, probe, max_duration)
    with c.lock:
        c.answering = True
        last = c.states[-1]
    if c.sync_mode == 'lockstep':
        c.answer(last)   # the state that is waiting
    # until the program is over, or the driver stops advancing for timeout
    progress = [len(c.program.rows), time.monotonic()]

    def over() -> bool:
        now, count = time.monotonic(), len(c.program.rows)
        if count != progress[0]:
            progress[:] = count, now
        return c.program.done or now - progress[1] > timeout
    c.wait(over, max_duration + timeout)
    ran = c.program.done
    with c.lock:
        c.answering = False
    rows = c.distinct()
    stamps = np.array([r[1] for r in rows], dtype=np.int64)
    advanced = len(c.program.rows) >= periods
    points.append(Point('state advances with the commands', advanced and ran,
                        f'{len(rows)} distinct stamps (wanted {periods} and the probe)'))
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
    ranges = np.array([(a.lower, a.upper) for a in axes])
    inside = bool(finite and np.all(p >= ranges[:, 0] - 0.01) and np.all(p <= ranges[:, 1] + 0.01))
    points.append(Point('position in metres, within the joint ranges', inside,
                        f'x, y, z in [{p.min():.4g}, {p.max():.4g}] (ranges '
                        f'{ranges.round(3).tolist()} m)'))
    plausible = bool(finite and np.abs(v).max() <= MAX_SPEED and np.abs(f).max() <= MAX_FORCE)
    points.append(Point('velocity [m/s] and force [N] plausible', plausible,
                        f'|v| max {np.abs(v).max():.3g} m/s (<= {MAX_SPEED:g}), |f| max '
                        f'{np.abs(f).max():.3g} N (<= {MAX_FORCE:g})'))
    if finite and probe:
        points.extend(probe_points(c.program, c.sync_mode, max_latency, stop_tolerance))
    with c.lock:
        pairs = [(arrival - c.command_sent[prev], k) for k, ((arrival, *_), prev) in
                 enumerate(zip(rows[1:], stamps[:-1])) if prev in c.command_sent]
        echoes = list(c.echoes)
    if c.sync_mode == 'lockstep' and pairs:
        latencies = [d for d, _ in pairs]
        late = [k for d, k in pairs if d > max_latency]
        points.append(latency_point(latencies, echoes, max_latency, c.period, late))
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
        # 0.2 s, longer while fewer than 3 came (a busy machine delays them all)
        time.sleep(0.2)
        c.wait(lambda: len(c.states) - count >= 3, timeout)
        with c.lock:
            again = c.states[count:]
        stalled = {r[1] for r in again}
        ok = len(again) >= 2 and len(stalled) == 1
        points.append(Point('unanswered: holds its period and re-announces it', ok,
                            f'{len(again)} states without commands, stamps '
                            f'{sorted(s * 1e-9 for s in stalled)[:3]}'))
        if c.role == 'follower':
            clock = list(c.clock)
            held = max(stalled) if stalled else (int(stamps[-1]) if len(stamps) else None)
            offset = None if not clock or held is None else held - clock[-1]
            points.append(Point("state stamps are the driver's /clock (sim time)",
                                offset == 0, 'no /clock received (the follower publishes its '
                                'sim time in lockstep)' if offset is None else
                                f'held state stamped {held * 1e-9:.4f} s, /clock '
                                f'{clock[-1] * 1e-9:.4f} s' + (
                                    '' if offset == 0 else f': the stamps are {offset * 1e-6:+.1f}'
                                    f' ms off the clock (stamps {"late" if offset > 0 else "early"})')))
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


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0, not {text}')
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='check-driver', description=__doc__.split('\n\n')[0],
                                     epilog='The probe moves the robot (docs/driver_contract.md; '
                                            'README "Extending it").')
    parser.add_argument('--role', required=True, choices=('leader', 'follower'))
    parser.add_argument('--namespace', default=None, help='the driver\'s namespace (default /ROLE)')
    parser.add_argument('--sync-mode', default='lockstep', choices=('lockstep', 'realtime'))
    parser.add_argument('--period', type=_positive, default=None,
                        help='control period [s] (default: config/control_period.yaml)')
    parser.add_argument('--periods', type=int, default=300,
                        help='periods to hold the robot before the probe (default 300)')
    parser.add_argument('--timeout', type=_positive, default=10.0, help='[s] for the first state')
    parser.add_argument('--world-frame', default='world',
                        help='the parent of <namespace>/base_link on /tf_static (default world)')
    parser.add_argument('--max-latency', type=_positive, default=0.05,
                        help='[s] lockstep: command -> next state beyond the checker\'s own echo '
                             "(default 0.05, the controller's hold_timeout); real time: the lag")
    parser.add_argument('--no-probe', dest='probe', action='store_false',
                        help='do not move the robot: signs, units, axes and offsets unchecked')
    parser.add_argument('--max-duration', type=_positive, default=120.0,
                        help='[s] the probe is cut short (a FAIL) past this (default 120)')
    parser.add_argument('--stop-tolerance', type=_positive, default=0.003,
                        help='[m] a reading at an end stop within this of the URDF limit '
                             '(default 0.003)')
    options = parser.parse_args(argv)
    if options.periods < 1:
        parser.error(f'--periods must be at least 1, not {options.periods}')
    checker = Checker(options.role, options.namespace or f'/{options.role}', options.sync_mode,
                      options.period or default_period(), options.world_frame)
    try:
        points = run_checks(checker, options.periods, options.timeout, options.max_latency,
                            options.probe, options.max_duration, options.stop_tolerance)
    finally:
        checker.close()
    for point in points:
        print(point.line(), flush=True)
    failed = [p for p in points if not p.ok]
    print(f'{len(points) - len(failed)} of {len(points)} points pass'
          + ('' if options.probe else ' (--no-probe: signs, units, axes, offsets unchecked)')
          + (f'; FAILED: {", ".join(p.name for p in failed)}' if failed else ''), flush=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
