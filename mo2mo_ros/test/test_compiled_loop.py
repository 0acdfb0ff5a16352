"""The compiled per-period work (control/compiled.py, control/_periods.c) equals the Python
reference (core/: BilateralController through ControlLoop, MujocoRobot, HandImpedance, ReplayPlan)
to 1e-9 over whole trials in every mode: bilateral with the operator's hand writing a character,
motion copy with a replay plan (to its end, cancelled at a feedback, enveloped under limits
lowered live), idle, hold, e-stop (and the resume after it); a non-finite reading stops both at
the same period. Each scenario runs twice on twin robots and loops built alike, once through
PythonPeriods and once through CompiledPeriods, in several calls (the state packed and unpacked
between them): every period's record (what robot_loop publishes), the stamps, and the state after
(physics, sensor noise generators, observers, law, the loop's bookkeeping, the replay, the
loop's outputs) must agree. Perturbed twins (a gain off by a millionth, another noise seed) must
not: the comparison can fail. Bad inputs are refused before they reach C.

Real MuJoCo robots (robots.MujocoRobot on the shipped model, the follower on paper), the real
ControlLoop; no ROS.
"""
from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

from mo2mo_ros.control import compiled
from mo2mo_ros.control.compiled import (COLUMN, MAX_PERIODS, CompiledPeriods, HandInput,
                                        PythonPeriods, hand_samples)
from mo2mo_ros.control.law import BilateralController, ControllerConfig
from mo2mo_ros.control.loop import BILATERAL, IDLE, MOTION_COPY, ControlLoop, Outputs
from mo2mo_ros.core.motion import Motion
from mo2mo_ros.core.replay import TrajectoryLimits, build_replay_plan
from mo2mo_ros.operator.hand import HandImpedance
from mo2mo_ros.operator.planner import plan_writing
from mo2mo_ros.robots import HOME, MujocoRobot, SensorConfig

# The library is built here, when the module is collected, not inside a test: a unit test starts
# no process, and a fresh clone's first use compiles (scripts/setup.sh builds it ahead of time).
# A build that fails fails this module's tests, saying why, not the whole suite's collection.
try:
    compiled.load()
    NOT_BUILT = ''
except RuntimeError as error:
    NOT_BUILT = str(error)


@pytest.fixture(autouse=True)
def built():
    if NOT_BUILT:
        pytest.fail(f'the compiled loop could not be built: {NOT_BUILT}', pytrace=False)

PERIOD = 1e-3
#: the conformance bound: every recorded value and every state agree this closely
TOLERANCE = 1e-9
BOTH = (PythonPeriods, CompiledPeriods)


# --- twins -------------------------------------------------------------------------------------
class Log(Outputs):
    """What the loop tells the world, in order; 'limit' events left out (the Python loop logs
    one per period, the compiled one per call: loop.limit_hits is compared instead).
    cancel_at: the replay is cancelled at the first feedback at or after this index."""

    def __init__(self, cancel_at: int | None = None):
        self.calls, self.loop, self.cancel_at = [], None, cancel_at

    def command(self, role, stamp_ns, force, observer):
        if observer is None:            # an e-stop's answer of a pending period
            self.calls.append(('command', role, stamp_ns, tuple(force)))

    def zero_force(self, role):
        self.calls.append(('zero_force', role))

    def status_changed(self):
        self.calls.append(('status',))

    def replay_feedback(self, replay):
        self.calls.append(('feedback', replay.index, replay.progress))
        if self.cancel_at is not None and replay.index >= self.cancel_at:
            self.loop.cancel_replay()

    def replay_ended(self, outcome):
        self.calls.append(('ended', outcome))

    def event(self, kind, message):
        if kind != 'limit':
            self.calls.append(('event', kind, message))


class Twin:
    """Two robots and a loop around them, built the same way every time, run by one runner."""

    def __init__(self, runner, period=PERIOD, sensors=True, seed=0, cancel_at=None,
                 **config):
        self.robots = {role: MujocoRobot(role, period, home=HOME,
                                         sensors=SensorConfig(seed=seed + i) if sensors else None)
                       for i, role in enumerate(('leader', 'follower'))}
        self.log = Log(cancel_at)
        self.loop = ControlLoop(BilateralController(ControllerConfig(period=period, **config)),
                                outputs=self.log)
        self.log.loop = self.loop
        self.runner = runner(self.loop, self.robots)
        self.records, self.stamps = [], []
        self.now = 100.0

    @property
    def stamp_ns(self) -> int:
        return self.robots['leader'].stamp_ns

    def run(self, n, hand=None, hold=False):
        self.now += 0.5
        result = self.runner.run(n, hand=hand, hold=hold, now=self.now)
        self.records.append(result.record)
        self.stamps.append(result.stamps)
        return result

    def run_plan(self, plan, impedance, chunk, extra=0, periods=None):
        """The operator writing `plan` from the next period, in calls of `chunk` periods: all of
        it and `extra` periods after, or its first `periods`."""
        start = self.stamp_ns
        total = periods or int(round(plan.duration / self.loop.config.period)) + extra
        while total > 0:
            n = min(chunk, total)
            stamps = self.stamp_ns + self.loop.period_ns * np.arange(n)
            self.run(n, HandInput(impedance, hand_samples(plan, start, stamps)))
            total -= n

    def record(self) -> np.ndarray:
        return np.concatenate(self.records)

    def state(self) -> dict:
        """Everything a period leaves behind that the next one reads, or a caller sees."""
        loop, law = self.loop, self.loop.law
        out = {'mode': loop.mode, 'enabled': law.enabled, 'periods_answered': loop.periods_answered,
               'last_stamp': dict(loop.last_stamp), 'limit_hits': loop.limit_hits,
               'stalled': loop.stalled, 'pending': dict(loop.pending),
               'last_state_wall': dict(loop.last_state_wall), 'calls': list(self.log.calls),
               'sync_offset': law.sync_offset, 'sync_remaining': law._sync_remaining,
               'saturation': vars(law.last_saturation)}
        for role in ('leader', 'follower'):
            robot, o = self.robots[role], law.observer(role)
            sim = robot.sim
            out[role] = {
                'qpos': sim.data.qpos, 'qvel': sim.data.qvel, 'qacc': sim.data.qacc,
                'time': sim.data.time, 'ctrl': sim.data.ctrl, 'stamp_ns': robot.stamp_ns,
                'hand': robot.hand, 'hand_force': sim._hand_force,
                'reading': (sim.measured_position, sim.measured_velocity,   # read() counts
                            sim.measured_external_force),
                'counters': (robot.rejected_inputs, robot.out_of_range_inputs,
                             robot.clamped_inputs, robot.non_finite_states),
                'observer': (o.position, o.velocity, o.observer_velocity, o._dob_state,
                             o._rfob_state, o.disturbance, o.external_force, o._primed),
                'applied': law.applied[role]}
            if sim.sensors is not None:
                out[role]['rng'] = sim._rng.bit_generator.state
                out[role]['sample'] = (sim._measured_position, sim._measured_velocity,
                                       sim._force_sample)
        replay = loop.replay
        if replay is not None:
            out['replay'] = {name: getattr(replay, name) for name in (
                'index', 'trajectory_start', 'trajectory_end', 'errors_recorded',
                'squared_position_error', 'squared_force_error', 'reference', 'limited_periods',
                'enveloped_periods', 'position_error', 'force_error')}
        return out


def assert_close(a, b, where='state'):
    """a == b, numbers within TOLERANCE (NaN equal to NaN), everything else exactly."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), f'{where}: {a.keys()} != {b.keys()}'
        for key in a:
            assert_close(a[key], b[key], f'{where}.{key}')
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), f'{where}: {a!r} != {b!r}'
        for i, (x, y) in enumerate(zip(a, b)):
            assert_close(x, y, f'{where}[{i}]')
    elif isinstance(a, (np.ndarray, float, np.floating)) and not isinstance(a, bool):
        x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        assert x.shape == y.shape, f'{where}: shapes {x.shape} != {y.shape}'
        np.testing.assert_allclose(x, y, rtol=0, atol=TOLERANCE, equal_nan=True, err_msg=where)
    else:
        assert a == b, f'{where}: {a!r} != {b!r}'


def assert_same(python: Twin, compiled_twin: Twin):
    """The two twins ran the same periods: records, stamps and states agree."""
    a, b = python.record(), compiled_twin.record()
    assert a.shape == b.shape, (a.shape, b.shape)
    for name, columns in COLUMN.items():
        np.testing.assert_allclose(b[:, columns], a[:, columns], rtol=0, atol=TOLERANCE,
                                   equal_nan=True, err_msg=f'record column {name}')
    np.testing.assert_array_equal(np.concatenate(python.stamps),
                                  np.concatenate(compiled_twin.stamps))
    assert_close(python.state(), compiled_twin.state())


def both(scenario, **twin):
    """The scenario on a Python twin and a compiled twin: (python, compiled)."""
    out = []
    for runner in BOTH:
        t = Twin(runner, **twin)
        scenario(t)
        out.append(t)
    return out


# --- whole trials, every mode ------------------------------------------------------------------
@pytest.fixture(scope='module')
def writing():
    """One trial's operator: '十' by the expert, seed 3, from where the leader rests."""
    plan = plan_writing('十', 'expert', seed=3, origin=(0.10, 0.10), start=HOME)
    return plan, HandImpedance.from_profile('expert')


def bilateral_trial(writing):
    plan, impedance = writing

    def scenario(t):
        t.loop.set_mode(BILATERAL)
        t.run_plan(plan, impedance, chunk=1500, extra=200)
    return scenario


@pytest.fixture(scope='module')
def written(writing):
    """The bilateral writing trial on both twins, and the follower's motion from it."""
    python, fast = both(bilateral_trial(writing))
    record = python.record()
    t = np.concatenate(python.stamps) * 1e-9
    motion = Motion(t - t[0], record[:, COLUMN['follower_position']],
                    record[:, COLUMN['follower_external_force']])
    return python, fast, motion


def test_bilateral_writing_trial_equal(written):
    python, fast, _ = written
    assert_same(python, fast)
    record = python.record()
    # a real trial: the follower pressed the paper, the hand pushed, the law worked
    assert record[:, COLUMN['follower_external_force']][:, 2].max() > 0.5
    assert np.abs(record[:, COLUMN['hand_force']]).max() > 1.0
    assert len(record) > 4000


def _replay_scenario(motion, cancel_at=None, lowered=None):
    def scenario(t):
        loop = t.loop
        plan = build_replay_plan(motion, t.robots['follower'].read().position, PERIOD,
                                 limits=loop.replay_limits)
        if lowered is not None:     # limits lowered live: the reference is slowed, forces capped
            loop.replay_limits = lowered
        t.run(300)                  # idle first
        loop.start_replay(plan)
        while loop.replay is not None:
            t.run(2500)             # the replay ends inside a call: idle after it
        t.run(200)
    return scenario


def test_motion_copy_replay_to_its_end_equal(written):
    motion = written[2]
    python, fast = both(_replay_scenario(motion))
    assert_same(python, fast)
    assert ('ended', 'done') in python.log.calls
    virtual = python.record()[:, COLUMN['virtual_leader_position']]
    assert np.isfinite(virtual).all(axis=1).sum() == len(motion)   # the trajectory's periods
    assert python.loop.mode == IDLE


def test_motion_copy_cancelled_and_enveloped_equal(written):
    motion = written[2]
    python, fast = both(_replay_scenario(motion), cancel_at=2000)
    assert_same(python, fast)
    assert ('ended', 'cancelled') in python.log.calls
    ws = python.loop.replay_limits
    lowered = TrajectoryLimits(ws.workspace_min, ws.workspace_max, max_force=1.0, max_speed=0.02)
    python, fast = both(_replay_scenario(motion, lowered=lowered))
    assert_same(python, fast)
    saturation = python.record()[:, COLUMN['saturation']]
    assert (saturation.astype(int) & compiled.SAT_ENVELOPE).sum() > 100    # the envelope acted


def test_idle_and_hold_equal():
    def scenario(t):
        leader = t.robots['leader']
        leader.set_hand([0.5, -0.3, -1.0])           # a constant hand, kept (hand=None)
        t.run(700)                                   # idle: gravity compensation, floating
        t.loop.set_mode(BILATERAL)
        t.run(400)
        t.run(300, hold=True)                        # hold: zero force, the observers follow
        t.run(500)
    for period in (PERIOD, 1e-4):                    # 10 substeps a period, and 1 (100 us)
        python, fast = both(scenario, period=period)
        assert_same(python, fast)
        hold = python.records[2]
        assert not np.any(hold[:, COLUMN['leader_command']]) and not np.any(
            hold[:, COLUMN['follower_command']])
        idle = python.records[0][:, COLUMN['follower_command']]
        assert idle[:, 2] == pytest.approx(0.3 * 9.81)


def test_estop_and_resume_equal(writing):
    plan, impedance = writing

    def scenario(t):
        t.loop.set_mode(BILATERAL)
        t.run_plan(plan, impedance, chunk=800, periods=2500)   # stopped while writing
        t.loop.estop(now=t.now, wall=1.7e9)
        t.run(600, HandInput(impedance, np.tile([0.12, 0.08, 0.0, 0, 0, 0, 2.0], (600, 1))))
        assert not t.loop.request_mode(BILATERAL)[0]  # latched
        t.loop.resume(now=t.now)
        assert t.loop.request_mode(BILATERAL)[0]
        t.run(1500)
    for sensors in (True, False):                    # the sensor model, and ideal sensors
        python, fast = both(scenario, sensors=sensors)
        assert_same(python, fast)
        stopped = python.records[-2]
        assert not np.any(stopped[:, COLUMN['leader_command']])
        assert not np.any(stopped[:, COLUMN['follower_command']])
        assert python.loop.mode == BILATERAL


def test_a_non_finite_reading_stops_both_at_the_same_period(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)     # MuJoCo's warning of the blow-up goes to ./MUJOCO_LOG.TXT

    def scenario(t):
        t.loop.set_mode(BILATERAL)
        t.run(250)
        follower = t.robots['follower']
        # the physics blows up (a finite reading first, then an overflow), and MuJoCo does not
        # reset it, as it would by itself
        follower.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        follower.sim.data.qvel[1] = 1e300
        result = t.run(100)
        t.result = result
    # ideal sensors: with the sensor model the Python reference raises on a position that is
    # not finite (BrushRobot._sample: round(inf)) before any reading could say so
    python, fast = both(scenario, sensors=False)
    assert_same(python, fast)
    for t in (python, fast):
        assert 0 < t.result.periods < 100 and 'follower reading is not finite' in t.result.stopped
        assert t.robots['follower'].non_finite_states == 1


# --- the comparison can fail -------------------------------------------------------------------
def test_perturbed_twins_are_told_apart(writing):
    plan, impedance = writing

    def scenario(t):
        t.loop.set_mode(BILATERAL)
        t.run_plan(plan, impedance, chunk=1000, periods=2000)
    python = Twin(PythonPeriods)
    scenario(python)
    for perturbed in ({'kp': 1200.0 * (1 + 1e-6)}, {'seed': 1}, {'dob_pole': 200.0 + 1e-6}):
        fast = Twin(CompiledPeriods, **perturbed)
        scenario(fast)
        with pytest.raises(AssertionError):
            assert_same(python, fast)
    # and one period more is a different trial
    fast = Twin(CompiledPeriods)
    scenario(fast)
    assert_same(python, fast)
    fast.run(1)
    with pytest.raises(AssertionError):
        assert_same(python, fast)


# --- bad inputs are refused before C -----------------------------------------------------------
def test_bad_inputs_are_refused():
    t = Twin(CompiledPeriods)
    loop, robots = t.loop, t.robots
    with pytest.raises(TypeError, match='exactly'):
        CompiledPeriods(loop, {'leader': robots['leader']})
    with pytest.raises(ValueError, match='is the follower'):
        CompiledPeriods(loop, {'leader': robots['follower'], 'follower': robots['leader']})
    with pytest.raises(ValueError, match='one loop has one period'):
        CompiledPeriods(loop, {'leader': MujocoRobot('leader', 2e-3), 'follower': robots['follower']})
    with pytest.raises(TypeError, match='ControlLoop'):
        CompiledPeriods(object(), robots)
    with pytest.raises(ValueError, match='not finite'):
        CompiledPeriods(ControlLoop(BilateralController(ControllerConfig(kp=float('nan')))), robots)
    for n in (-1, True, 1.5, MAX_PERIODS + 1, '10'):
        with pytest.raises(ValueError, match='periods must be an integer'):
            t.runner.run(n)
    impedance = HandImpedance()
    with pytest.raises(TypeError, match='HandInput'):
        t.runner.run(3, hand=np.zeros((3, 7)))
    for samples in (np.zeros((2, 7)), np.zeros((3, 6)), np.full((3, 7), np.nan),
                    np.zeros((3, 7), dtype=np.float32)):
        with pytest.raises(ValueError, match='hand samples'):
            t.runner.run(3, hand=HandInput(impedance, samples))
    with pytest.raises(ValueError, match='max_force_n'):
        t.runner.run(3, hand=HandInput(HandImpedance(max_force_n=0.0), np.zeros((3, 7))))
    with pytest.raises(ValueError, match="hold is bilateral"):
        t.runner.run(3, hold=True)                    # idle: there is no hold
    loop.set_mode(MOTION_COPY)
    loop.mode = 'dancing'
    with pytest.raises(ValueError, match='none of'):
        t.runner.run(3)
    loop.mode = IDLE
    robots['follower'].write(np.zeros(3))             # one robot a period ahead
    with pytest.raises(ValueError, match='different periods'):
        t.runner.run(3)
    robots['leader'].write(np.zeros(3))
    loop.receive('leader', robots['leader'].stamp_ns, np.zeros(3), 0.0)   # half a period
    with pytest.raises(ValueError, match='half answered'):
        t.runner.run(3)
    # nothing ran: the robots are where the refusals found them
    assert robots['leader'].stamp_ns == robots['follower'].stamp_ns == loop.period_ns


def test_the_library_builds_warning_free_and_a_missing_compiler_says_how_to_fix(monkeypatch,
                                                                                 tmp_path):
    assert compiled.build_log().strip() == '', compiled.build_log()
    assert compiled.library_path().is_file()
    monkeypatch.setenv('MO2MO_CONTROL_BUILD', str(tmp_path))   # a fresh clone's: nothing built
    monkeypatch.setenv('CC', 'no-such-cc')
    with pytest.raises(RuntimeError) as refused:
        compiled.build()
    message = str(refused.value)
    assert '\n' not in message and 'no C compiler' in message and 'apt-get install gcc' in message
    assert '--build' in message and os.listdir(tmp_path) == []
