"""The loop's per-period work compiled: N control periods in one call to C (issue 31).

One period is what nodes/robot_loop.py RobotLoop.step does without ROS: read both MujocoRobots
(their sensor model), the hand's force on the leader (HandImpedance to an operator plan's
sample, when given), the law (BilateralController through ControlLoop: bilateral, motion copy
with a replay plan, idle; the hold's and the e-stop's zero force), write both robots (command
checked and clamped, the physics' substeps of mj_step, the next sensor sample). `_periods.c`
does it against the MuJoCo wheel's own libmujoco and headers, on the very mjModel / mjData the
Python robots hold (MjModel._address, MjData._address).

    from mo2mo_ros.control.compiled import CompiledPeriods, PythonPeriods
    periods = CompiledPeriods(loop, robots)   # loop: ControlLoop, robots: {'leader': MujocoRobot, ...}
    result = periods.run(1000)                # 1000 periods; result.stamps, result.record

The Python code stays the reference: `PythonPeriods` runs the same periods in Python (law.py,
loop.py's ControlLoop, MujocoRobot) with the same interface, and test/test_compiled_loop.py holds both equal
(to 1e-9) over whole trials in every mode. Nothing is substituted: a caller picks one explicitly.

Between calls the state lives in the Python objects (observers, law, sensor samples, stamps,
counters, the replay plan, ControlLoop's bookkeeping): each call packs it into C structs and
unpacks it back, so that after run(n) the objects are where n Python periods would have left
them (the sensor noise too: the same generator, its draws made in bulk). A call costs tens of
microseconds beyond its periods: run batches, not one period a call. Outputs.command and
virtual_leader are not called per period: each period's samples come back in `record` (columns
RECORD_COLUMNS: what robot_loop publishes); mode changes, replay feedback and end, status and a
'limit' event (one per batch that hit a limit) still go to the loop's Outputs.

Build: the shared library is compiled on first use with the system C compiler ($CC or cc) into
<repo>/build/mo2mo_control/ (ignored by git; MO2MO_CONTROL_BUILD moves it), named by a hash of
the source, the flags and libmujoco, so a change rebuilds it; the compiler's messages beside it
(<library>.log: empty, the source compiles without a warning). Without a compiler the first use
raises a one-line RuntimeError saying how to fix it. Ahead of time (scripts/setup.sh):

    python -m mo2mo_ros.control.compiled --build

Every input is checked here before it reaches C (types, shapes, finiteness, modes, matching
periods and stamps); the C code trusts what this module hands it. The caller holds the robots
(no other thread steps their MjData during a call: ctypes lets the GIL go while C runs).
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
import hashlib
import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import threading
import time

import numpy as np

from mo2mo_ros.control.law import BilateralController, Saturation
from mo2mo_ros.control.loop import BILATERAL, MODES, MOTION_COPY, ControlLoop, Outputs
from mo2mo_ros.core.names import ROLES
from mo2mo_ros.robots import MujocoRobot

SOURCE = Path(__file__).with_name('_periods.c')
#: no fused multiply-add and no fast math: the same IEEE operations as the Python reference;
#: warnings on (the source compiles without any: test_compiled_loop reads the build's log)
CFLAGS = ('-O2', '-std=c11', '-fPIC', '-shared', '-ffp-contract=off', '-fno-fast-math',
          '-Wall', '-Wextra')
#: at most this many periods a call (a record is 464 bytes a period: 464 MB at the most)
MAX_PERIODS = 1_000_000
#: the columns of a period's record, in order, each (name, width)
RECORD_COLUMNS = (
    ('leader_position', 3), ('leader_velocity', 3), ('leader_external_force', 3),
    ('follower_position', 3), ('follower_velocity', 3), ('follower_external_force', 3),
    ('hand_force', 3), ('leader_command', 3), ('follower_command', 3),
    ('leader_motion_position', 3), ('leader_motion_velocity', 3),
    ('leader_motion_external_force', 3),
    ('follower_motion_position', 3), ('follower_motion_velocity', 3),
    ('follower_motion_external_force', 3),
    ('virtual_leader_position', 3), ('virtual_leader_velocity', 3),
    ('virtual_leader_force', 3),
    ('saturation', 1), ('hand_problem', 1), ('leader_command_problem', 1),
    ('follower_command_problem', 1))
N_COLUMNS = sum(width for _, width in RECORD_COLUMNS)
#: record columns by name: a slice each
COLUMN = {}
_at = 0
for _name, _width in RECORD_COLUMNS:
    COLUMN[_name] = slice(_at, _at + _width)
    _at += _width
del _at, _name, _width
#: the saturation column's bits
SAT_FORCE, SAT_WORKSPACE, SAT_ENVELOPE = 1, 2, 4
#: what write() / set_hand() did, as the problem columns code it (robots/robot.py's strings)
PROBLEM_CODES = {'': 0, 'not finite': 1, 'clamped': 2, 'beyond range': 2}
#: the C modes; HOLD: zero force to both robots, the observers following (step_released)
C_IDLE, C_BILATERAL, C_MOTION_COPY, C_HOLD = 0, 1, 2, 3

D3 = ctypes.c_double * 3
I64, I32, DBL = ctypes.c_int64, ctypes.c_int32, ctypes.c_double


class _Observer(ctypes.Structure):
    _fields_ = [(name, D3) for name in ('position', 'velocity', 'observer_velocity', 'dob_state',
                                        'rfob_state', 'disturbance', 'external_force')] + [
        ('has_position', I32), ('primed', I32)]


class _Config(ctypes.Structure):
    _fields_ = [('period', DBL), ('kp', DBL), ('kd', DBL), ('kf', DBL),
                ('common_mode_damping', D3), ('pseudo_derivative_pole', DBL),
                ('force_filter_pole', DBL), ('dob_pole', DBL), ('observer_velocity_pole', DBL),
                ('nominal_mass', D3), ('viscous_friction', D3), ('gravity_axis_mass', DBL),
                ('max_force', DBL), ('workspace_min', D3), ('workspace_max', D3)]


class _Law(ctypes.Structure):
    _fields_ = [('observer', _Observer * 2), ('applied', D3 * 2), ('sync_offset', D3),
                ('sync_periods', I64), ('sync_remaining', I64), ('limit_hits', I64),
                ('enabled', I32), ('sat_force', I32), ('sat_workspace', I32),
                ('sat_envelope', I32)]


class _Robot(ctypes.Structure):
    _fields_ = [(name, D3) for name in (
        'measured_position', 'measured_velocity', 'force_sample', 'measured_force', 'hand',
        'hand_force', 'command_min', 'command_max')] + [
        (name, DBL) for name in ('resolution', 'encoder_noise', 'force_noise', 'max_hand_force',
                                 'timestep')] + [
        (name, I64) for name in ('substeps', 'stamp_ns', 'period_ns', 'rejected_inputs',
                                 'out_of_range_inputs', 'clamped_inputs', 'non_finite_states')] + [
        (name, I32) for name in ('has_sensors', 'tool_body', 'paper_geom', 'tip_geom',
                                 'with_hand', 'pad')]


_P = ctypes.POINTER(ctypes.c_double)


class _Replay(ctypes.Structure):
    _fields_ = [('position', _P), ('velocity', _P), ('force', _P)] + [
        (name, I64) for name in ('length', 'trajectory_start', 'trajectory_end', 'index',
                                 'limited_periods', 'enveloped_periods', 'errors_recorded')] + [
        (name, D3) for name in ('reference', 'squared_position_error', 'squared_force_error',
                                'position_error', 'force_error')] + [
        ('max_force', DBL), ('max_speed', DBL), ('has_reference', I32), ('has_error', I32)]


class _Hand(ctypes.Structure):
    _fields_ = [('plan', _P), ('stiffness', D3), ('damping', D3), ('max_force', DBL)]


_STRUCTS = (_Observer, _Config, _Law, _Robot, _Replay, _Hand)


# --- build and load ------------------------------------------------------------------------------
def mujoco_dir() -> Path:
    """The mujoco wheel's folder: libmujoco.so.* and include/mujoco/*.h."""
    import mujoco
    return Path(mujoco.__file__).resolve().parent


def _libmujoco(folder: Path) -> Path:
    found = sorted(folder.glob('libmujoco.so*'))
    if not found or not (folder / 'include' / 'mujoco' / 'mujoco.h').is_file():
        raise RuntimeError(f'no libmujoco.so* and include/mujoco/mujoco.h in {folder}: the mujoco '
                           'wheel is not the one this was written for (pip install mujoco)')
    return found[0]


def build_dir() -> Path:
    """Where the library is built: $MO2MO_CONTROL_BUILD, else <repo>/build/mo2mo_control."""
    own = os.environ.get('MO2MO_CONTROL_BUILD')
    if own:
        return Path(own)
    root = Path(os.environ.get('MO2MO_ROOT') or Path(__file__).resolve().parents[3])
    return root / 'build' / 'mo2mo_control'


def compiler() -> str:
    """The C compiler: $CC, else cc, gcc or clang on PATH; RuntimeError in one line if none."""
    names = [os.environ['CC']] if os.environ.get('CC') else ['cc', 'gcc', 'clang']
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    tried = f'$CC={names[0]}' if os.environ.get('CC') else 'cc, gcc, clang'
    raise RuntimeError(f'no C compiler found for the compiled control loop (tried {tried} on '
                       'PATH): install one (apt-get install gcc) or set CC to one, then `python -m '
                       'mo2mo_ros.control.compiled --build`')


def library_path() -> Path:
    """The library's path for this source, these flags and this libmujoco (built or not)."""
    folder = mujoco_dir()
    lib = _libmujoco(folder)
    key = hashlib.sha256(SOURCE.read_bytes() + repr(CFLAGS).encode() + str(lib).encode()
                         + str(lib.stat().st_size).encode()).hexdigest()[:16]
    return build_dir() / f'libmo2mo_periods-{key}.so'


_build_lock = threading.Lock()


def build(force: bool = False) -> Path:
    """Compile _periods.c against the mujoco wheel's libmujoco if not built already; its path."""
    target = library_path()
    with _build_lock:
        if target.is_file() and not force:
            return target
        folder = mujoco_dir()
        lib = _libmujoco(folder)
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_name(f'{target.name}.{os.getpid()}.tmp')
        argv = [compiler(), *CFLAGS, f'-I{folder / "include"}', str(SOURCE), '-o', str(partial),
                f'-L{folder}', f'-l:{lib.name}', f'-Wl,-rpath,{folder}', '-lm']
        done = subprocess.run(argv, capture_output=True, text=True)
        if done.returncode != 0:
            partial.unlink(missing_ok=True)
            raise RuntimeError(f'building {SOURCE.name} failed ({" ".join(argv)}): '
                               f'{done.stderr.strip()[-2000:]}')
        log_path(target).write_text(done.stderr)   # before the library: it names a finished build
        os.replace(partial, target)
        return target


def log_path(library: Path) -> Path:
    """The compiler's messages of the build of `library` (empty: no warning)."""
    return library.with_name(f'{library.name}.log')


def build_log() -> str:
    """What the compiler said building the current library ('' when nothing; built first)."""
    path = log_path(build())
    return path.read_text() if path.is_file() else ''


_library = None


def load() -> ctypes.CDLL:
    """The compiled library (built on first use), its functions typed and its structs checked."""
    global _library
    if _library is not None:
        return _library
    import mujoco  # noqa: F401 - libmujoco loaded by the bindings first: one copy in the process
    lib = ctypes.CDLL(str(build()))
    lib.mo2mo_run_periods.restype = ctypes.c_int64
    lib.mo2mo_run_periods.argtypes = [
        ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
        ctypes.POINTER(_Robot), ctypes.POINTER(_Law), ctypes.POINTER(_Config), ctypes.c_int32,
        ctypes.POINTER(_Replay), ctypes.POINTER(_Hand), _P, _P, ctypes.c_int64,
        ctypes.POINTER(ctypes.c_int64), _P]
    lib.mo2mo_struct_sizes.restype = ctypes.c_int64
    lib.mo2mo_struct_sizes.argtypes = [ctypes.POINTER(ctypes.c_int64)]
    lib.mo2mo_probe.restype = ctypes.c_double
    lib.mo2mo_probe.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(ctypes.c_int64)]
    sizes = (ctypes.c_int64 * 6)()
    columns = lib.mo2mo_struct_sizes(sizes)
    expected = [ctypes.sizeof(s) for s in _STRUCTS]
    if list(sizes) != expected or columns != N_COLUMNS:
        raise RuntimeError(f'{SOURCE.name} and compiled.py disagree on the structs (C sizes '
                           f'{list(sizes)}, {columns} columns; Python {expected}, {N_COLUMNS}): '
                           'edit both together')
    _library = lib
    return lib


def addresses(robot: MujocoRobot) -> tuple[int, int]:
    """The robot's mjModel* and mjData* (the bindings' _address), checked through C: the model's
    nq and the data's time read there must be the bindings' own."""
    model, data = robot.model, robot.data
    m, d = getattr(model, '_address', None), getattr(data, '_address', None)
    if not isinstance(m, int) or not isinstance(d, int) or not m or not d:
        raise RuntimeError('these mujoco bindings give no MjModel._address / MjData._address: '
                           'the compiled loop needs mujoco 3.x/4.x (requirements.txt)')
    nq = ctypes.c_int64()
    time = load().mo2mo_probe(m, d, ctypes.byref(nq))
    if nq.value != model.nq or time != data.time:
        raise RuntimeError(f'MjModel._address / MjData._address are not an mjModel* / mjData* '
                           f'here (nq {nq.value} != {model.nq} or time {time} != {data.time})')
    return m, d


# --- inputs ----------------------------------------------------------------------------------------
@dataclass
class HandInput:
    """The operator's hand for a run: HandImpedance `impedance` toward `samples` (n, 7): per
    period the plan's position (3), velocity (3) and press force, as OperatorNode.hand_force
    samples its plan at the period's stamp (hand_samples())."""
    impedance: object
    samples: np.ndarray


def hand_samples(plan, start_ns: int, stamps) -> np.ndarray:
    """(n, 7) the plan's (position, velocity, press force) at each stamp [ns], the plan started at
    start_ns, as OperatorNode.hand_force takes them (plan.sample((stamp - start) * 1e-9))."""
    out = np.empty((len(stamps), 7))
    for k, stamp in enumerate(stamps):
        p, v, press = plan.sample((int(stamp) - int(start_ns)) * 1e-9)
        out[k, :3], out[k, 3:6], out[k, 6] = p, v, press
    return out


@dataclass
class Periods:
    """What a run did: `periods` run (fewer than asked when a robot's reading was not finite:
    `stopped` says which), their `stamps` [ns] and `record` (periods, N_COLUMNS) or None."""
    periods: int
    stamps: np.ndarray
    record: np.ndarray | None
    stopped: str = ''

    def column(self, name: str) -> np.ndarray:
        return self.record[:, COLUMN[name]]


def _finite_vector(value, what: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (3,) or not np.isfinite(array).all():
        raise ValueError(f'{what} must be 3 finite numbers, not {value!r}')
    return array


def _count(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= MAX_PERIODS:
        raise ValueError(f'periods must be an integer 0..{MAX_PERIODS}, not {n!r}: run longer '
                         'stretches as several calls')
    return int(n)


def _check_hand(hand, n: int) -> HandInput | None:
    if hand is None:
        return None
    if not isinstance(hand, HandInput):
        raise TypeError(f'hand must be a HandInput (impedance, samples), not {type(hand).__name__}')
    samples = np.asarray(hand.samples)
    if samples.dtype != np.float64 or samples.shape != (n, 7) or not np.isfinite(samples).all():
        raise ValueError(f'hand samples must be ({n}, 7) finite float64 (one row a period), not '
                         f'{samples.dtype} {samples.shape}')
    imp = hand.impedance
    for name in ('stiffness', 'damping'):
        _finite_vector(getattr(imp, name), f'hand {name}')
    max_force = float(imp.max_force_n)
    if not (math.isfinite(max_force) and max_force > 0):
        raise ValueError(f'hand max_force_n must be a positive finite number, not {max_force!r}')
    return HandInput(imp, np.ascontiguousarray(samples))


class _Runner:
    """What both implementations share: the checks, the mode, the loop's bookkeeping."""

    def __init__(self, loop: ControlLoop, robots: dict):
        if not isinstance(loop, ControlLoop) or not isinstance(loop.law, BilateralController):
            raise TypeError('loop must be a control.loop.ControlLoop around a '
                            'BilateralController')
        if set(robots) != set(ROLES) or not all(isinstance(robots[r], MujocoRobot) for r in ROLES):
            raise TypeError(f'robots must be {{role: MujocoRobot}} for exactly {ROLES}, not '
                            f'{ {r: type(x).__name__ for r, x in robots.items()} }')
        if tuple(loop.robots) != tuple(ROLES):
            raise ValueError(f'the loop must drive both robots {ROLES}, not {loop.robots}')
        c = loop.config
        for role in ROLES:
            robot = robots[role]
            if robot.role != role:
                raise ValueError(f"robots['{role}'] is the {robot.role}")
            if abs(robot.period - c.period) > 1e-12 or robot.period_ns != loop.period_ns:
                raise ValueError(f'the {role} runs at {robot.period:g} s, the controller at '
                                 f'{c.period:g} s: one loop has one period')
        self.loop, self.robots = loop, robots

    def _mode(self, hold: bool) -> int:
        loop = self.loop
        if loop.mode not in MODES:
            raise ValueError(f'loop mode {loop.mode!r} is none of {MODES}')
        if hold and loop.mode != BILATERAL:
            raise ValueError(f'hold is bilateral mode\'s (a silent partner), not {loop.mode}\'s')
        if any(loop.pending[r] is not None for r in ROLES):
            raise ValueError('a period is half answered (a state pending): finish it first')
        stamps = {self.robots[r].stamp_ns for r in ROLES}
        if len(stamps) != 1:
            raise ValueError(f'the robots are at different periods ({sorted(stamps)} ns): '
                             'lockstep them first (ControlLoop answers the one behind alone)')
        last = loop.last_stamp['follower']
        if last >= 0 and stamps.pop() - last != loop.period_ns:
            raise ValueError(f'the robots are not at the period after the last answered '
                             f'({last} ns): a period mismatch is ControlLoop\'s to handle')
        if hold:
            return C_HOLD
        if loop.mode == BILATERAL:
            return C_BILATERAL
        if loop.mode == MOTION_COPY and loop.replay is not None and not loop.replay.done:
            return C_MOTION_COPY
        return C_IDLE

    def _answered(self, periods: int, last_stamp: int, now: float, limit_hits_before: int):
        """ControlLoop's bookkeeping of `periods` lockstep periods answered, the last at
        last_stamp, heard at steady time now."""
        loop = self.loop
        if periods <= 0:
            return
        for role in ROLES:
            loop.last_state_wall[role] = now
            loop.pending_since[role] = now
            loop.pending[role] = None
            loop.last_stamp[role] = last_stamp
        before = loop.periods_answered
        loop.periods_answered += periods
        if loop.limit_hits > limit_hits_before:
            sat = loop.law.last_saturation
            what = ' and '.join(w for w, hit in (('force', sat.force), ('workspace', sat.workspace),
                                                 ('replay envelope', sat.envelope)) if hit)
            loop.out.event('limit', f'{what or "a"} limit hit: command saturated '
                                    f'({loop.limit_hits} periods so far)')
        if loop.stalled or before < loop.ready_periods <= loop.periods_answered:
            if loop.stalled:
                loop.out.event('resumed', 'lockstep running again')
            loop.stalled = ''
            loop.out.status_changed()

    def _bookkeeps(self, mode: int) -> bool:
        """Whether run() does ControlLoop's bookkeeping of the periods _run ran."""
        return True

    def _chunks(self, n: int, mode: int):
        """Up to n periods in chunks ending where ControlLoop acts between periods: a replay's
        feedback (every feedback_periods) and its end."""
        if mode != C_MOTION_COPY:
            return min(n, MAX_PERIODS)
        replay, fp = self.loop.replay, self.loop.feedback_periods
        to_feedback = fp - replay.index % fp
        return min(n, to_feedback, len(replay) - replay.index)

    def _after_chunk(self, mode: int) -> None:
        loop = self.loop
        replay = loop.replay
        if mode == C_MOTION_COPY and replay is not None:
            loop.advance_replay(replay)   # feedback, then the end: as after a Python period

    def run(self, n: int, hand: HandInput | None = None, hold: bool = False,
            now: float | None = None, record: bool = True) -> Periods:
        """n periods in the loop's current mode (a replay that ends within goes on idle, as the
        loop does); hand: the operator's HandInput (None: the leader keeps its hand force);
        hold: bilateral's hold (zero force to both robots, observers following); now: the
        steady clock the loop hears the states at (default time.monotonic())."""
        n = _count(n)
        hand = _check_hand(hand, n)
        now = time.monotonic() if now is None else float(now)
        stamps = np.empty(n, dtype=np.int64)
        rec = np.empty((n, N_COLUMNS)) if record else None
        done, stopped = 0, ''
        while done < n and not stopped:
            mode = self._mode(bool(hold))
            size = self._chunks(n - done, mode)
            hits = self.loop.limit_hits
            ran, stopped = self._run(mode, size, None if hand is None else
                                     HandInput(hand.impedance, hand.samples[done:done + size]),
                                     now, stamps[done:done + size],
                                     None if rec is None else rec[done:done + size])
            if ran and self._bookkeeps(mode):
                self._answered(ran, int(stamps[done + ran - 1]), now, hits)
            if ran:
                done += ran
                if ran == size:
                    self._after_chunk(mode)
        return Periods(done, stamps[:done], None if rec is None else rec[:done], stopped)


class CompiledPeriods(_Runner):
    """The periods in C (_periods.c); see the module docstring."""

    def __init__(self, loop: ControlLoop, robots: dict):
        super().__init__(loop, robots)
        self.lib = load()
        self.pointers = {r: addresses(robots[r]) for r in ROLES}
        for role in ROLES:
            robot = robots[role]
            model = robot.model
            if (model.nq, model.nv, model.nu) != (3, 3, 3):
                raise ValueError(f'the {role} model has nq, nv, nu = {model.nq}, {model.nv}, '
                                 f'{model.nu}: the compiled loop knows the 3-axis brush robot')
            sim = robot.sim
            for name, index, count in (('tool body', sim._tool_body, model.nbody),
                                       ('paper geom', sim._paper_geom, model.ngeom),
                                       ('brush tip geom', sim._tip_geom, model.ngeom)):
                if not 0 <= index < count:
                    raise ValueError(f'the {role} model has no {name} {index}')
        self.config = self._pack_config()
        self.law = _Law()
        self.robot_structs = (_Robot * 2)()

    def _pack_config(self) -> _Config:
        c = self.loop.config
        out = _Config()
        for name in ('period', 'kp', 'kd', 'kf', 'pseudo_derivative_pole', 'force_filter_pole',
                     'dob_pole', 'observer_velocity_pole', 'gravity_axis_mass', 'max_force'):
            value = float(getattr(c, name))
            if not math.isfinite(value):
                raise ValueError(f'controller {name} = {value!r} is not finite')
            setattr(out, name, value)
        if not out.period > 0:
            raise ValueError(f'controller period must be > 0, not {out.period}')
        for name in ('common_mode_damping', 'nominal_mass', 'viscous_friction', 'workspace_min',
                     'workspace_max'):
            getattr(out, name)[:] = _finite_vector(getattr(c, name), f'controller {name}').tolist()
        return out

    # --- the state, Python objects <-> structs ----------------------------------------------
    def _pack(self) -> None:
        law, s = self.loop.law, self.law
        for i, role in enumerate(ROLES):
            o, so = law.observer(role), s.observer[i]
            so.has_position = o.position is not None
            so.position[:] = (0.0, 0.0, 0.0) if o.position is None else _finite_vector(
                o.position, f'{role} observer position').tolist()
            for name in ('velocity', 'observer_velocity', 'disturbance', 'external_force'):
                getattr(so, name)[:] = np.asarray(getattr(o, name), float).tolist()
            so.dob_state[:] = np.asarray(o._dob_state, float).tolist()
            so.rfob_state[:] = np.asarray(o._rfob_state, float).tolist()
            so.primed = bool(o._primed)
            s.applied[i][:] = np.asarray(law.applied[role], float).tolist()
        s.sync_offset[:] = np.asarray(law.sync_offset, float).tolist()
        s.sync_periods, s.sync_remaining = int(law._sync_periods), int(law._sync_remaining)
        s.limit_hits = self.loop.limit_hits
        s.enabled = bool(law.enabled)
        sat = law.last_saturation
        s.sat_force, s.sat_workspace, s.sat_envelope = sat.force, sat.workspace, sat.envelope
        for i, role in enumerate(ROLES):
            robot, sr = self.robots[role], self.robot_structs[i]
            sim = robot.sim
            sr.has_sensors = sim.sensors is not None
            if sr.has_sensors:
                sr.measured_position[:] = sim._measured_position
                sr.measured_velocity[:] = sim._measured_velocity
                sr.force_sample[:] = sim._force_sample
                sr.resolution, sr.encoder_noise = sim._resolution, sim._encoder_noise
                sr.force_noise = sim._force_noise
            sr.hand[:] = np.asarray(robot.hand, float).tolist()
            sr.hand_force[:] = sim._hand_force.tolist()
            sr.command_min[:], sr.command_max[:] = robot.command_min, robot.command_max
            sr.max_hand_force = robot.max_hand_force
            sr.timestep = float(robot.model.opt.timestep)
            sr.substeps, sr.stamp_ns, sr.period_ns = robot.substeps, robot.stamp_ns, robot.period_ns
            for name in ('rejected_inputs', 'out_of_range_inputs', 'clamped_inputs',
                         'non_finite_states'):
                setattr(sr, name, getattr(robot, name))
            sr.tool_body, sr.paper_geom, sr.tip_geom = sim._tool_body, sim._paper_geom, sim._tip_geom

    def _unpack(self) -> None:
        law, s = self.loop.law, self.law
        for i, role in enumerate(ROLES):
            o, so = law.observer(role), s.observer[i]
            o.position = np.array(so.position[:]) if so.has_position else None
            for name in ('velocity', 'observer_velocity', 'disturbance', 'external_force'):
                setattr(o, name, np.array(getattr(so, name)[:]))
            o._dob_state, o._rfob_state = np.array(so.dob_state[:]), np.array(so.rfob_state[:])
            o._primed = bool(so.primed)
            law.applied[role] = np.array(s.applied[i][:])
        law.sync_offset = np.array(s.sync_offset[:])
        law._sync_remaining = s.sync_remaining
        self.loop.limit_hits = s.limit_hits
        law.last_saturation = Saturation(bool(s.sat_force), bool(s.sat_workspace),
                                         bool(s.sat_envelope))
        for i, role in enumerate(ROLES):
            robot, sr = self.robots[role], self.robot_structs[i]
            sim = robot.sim
            if sr.has_sensors:
                sim._measured_position = tuple(sr.measured_position)
                sim._measured_velocity = tuple(sr.measured_velocity)
                sim._force_sample = tuple(sr.force_sample)
                sim._measured_force = None      # evaluated again at the next read(): the same
            robot.hand = np.array(sr.hand[:])
            sim._hand_force[:] = sr.hand_force[:]
            robot.stamp_ns = sr.stamp_ns
            for name in ('rejected_inputs', 'out_of_range_inputs', 'clamped_inputs',
                         'non_finite_states'):
                setattr(robot, name, getattr(sr, name))

    @staticmethod
    def _pack_replay(loop: ControlLoop):
        replay = loop.replay
        arrays = []
        for name in ('position', 'velocity', 'force'):
            array = np.ascontiguousarray(getattr(replay, name), dtype=np.float64)
            if array.ndim != 2 or array.shape[1] != 3 or len(array) != len(replay.position):
                raise ValueError(f'replay {name} must be (N, 3), not {array.shape}')
            arrays.append(array)
        n = len(arrays[0])
        if not (0 <= replay.trajectory_start <= n and 0 <= replay.trajectory_end <= n
                and 0 <= replay.index < n):
            raise ValueError(f'replay indices out of its {n} samples (start '
                             f'{replay.trajectory_start}, end {replay.trajectory_end}, index '
                             f'{replay.index})')
        r = _Replay()
        r.position, r.velocity, r.force = (a.ctypes.data_as(_P) for a in arrays)
        r.length, r.trajectory_start, r.trajectory_end = n, replay.trajectory_start, replay.trajectory_end
        r.index = replay.index
        r.limited_periods, r.enveloped_periods = replay.limited_periods, replay.enveloped_periods
        r.errors_recorded = replay.errors_recorded
        r.has_reference = replay.reference is not None
        if r.has_reference:
            r.reference[:] = _finite_vector(replay.reference, 'replay reference').tolist()
        r.squared_position_error[:] = np.asarray(replay.squared_position_error, float).tolist()
        r.squared_force_error[:] = np.asarray(replay.squared_force_error, float).tolist()
        r.has_error = bool(replay.position_error)
        limits = loop.replay_limits
        r.max_force, r.max_speed = float(limits.max_force), float(limits.max_speed)
        return r, arrays

    @staticmethod
    def _unpack_replay(loop: ControlLoop, r: _Replay) -> None:
        replay = loop.replay
        replay.index = r.index
        replay.limited_periods, replay.enveloped_periods = r.limited_periods, r.enveloped_periods
        replay.errors_recorded = r.errors_recorded
        replay.reference = np.array(r.reference[:]) if r.has_reference else None
        replay.squared_position_error = np.array(r.squared_position_error[:])
        replay.squared_force_error = np.array(r.squared_force_error[:])
        if r.has_error:
            replay.position_error[:] = [np.array(r.position_error[:])]
            replay.force_error[:] = [np.array(r.force_error[:])]

    def _normals(self, n: int):
        """(n, 6) standard normals per robot, drawn from its own generator as n samples would
        draw them, and the generators' states before (to redraw fewer)."""
        out, states = [], []
        for role in ROLES:
            sim = self.robots[role].sim
            if sim.sensors is None:
                out.append(np.zeros((n, 6)))
                states.append(None)
            else:
                states.append(sim._rng.bit_generator.state)
                out.append(sim._rng.standard_normal(size=(n, 6)))
        return out, states

    def _run(self, mode, n, hand, now, stamps, record):
        loop = self.loop
        self._pack()
        replay, keep = (self._pack_replay(loop) if mode == C_MOTION_COPY else (None, None))
        hand_struct = None
        if hand is not None:
            hand_struct = _Hand()
            hand_struct.plan = hand.samples.ctypes.data_as(_P)
            hand_struct.stiffness[:] = np.asarray(hand.impedance.stiffness, float).tolist()
            hand_struct.damping[:] = np.asarray(hand.impedance.damping, float).tolist()
            hand_struct.max_force = float(hand.impedance.max_force_n)
        normals, states = self._normals(n)
        faults = [self.robots[r].non_finite_states for r in ROLES]
        (ml, dl), (mf, df) = self.pointers['leader'], self.pointers['follower']
        rec_ptr = None if record is None else record.ctypes.data_as(_P)
        ran = self.lib.mo2mo_run_periods(
            ml, dl, mf, df, self.robot_structs, ctypes.byref(self.law), ctypes.byref(self.config),
            mode, None if replay is None else ctypes.byref(replay),
            None if hand_struct is None else ctypes.byref(hand_struct),
            normals[0].ctypes.data_as(_P), normals[1].ctypes.data_as(_P), n,
            stamps.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), rec_ptr)
        del keep
        self._unpack()
        if replay is not None:
            self._unpack_replay(loop, replay)
        stopped = ''
        if ran < n:
            for role, state in zip(ROLES, states):   # the draws of the periods that ran only
                if state is not None:
                    sim = self.robots[role].sim
                    sim._rng.bit_generator.state = state
                    sim._rng.standard_normal(size=(ran, 6))
            # the robot whose reading stopped the run counted it (robot_read in C)
            bad = [r for r, before in zip(ROLES, faults)
                   if self.robots[r].non_finite_states > before]
            stopped = f'the {bad[0] if bad else "leader"} reading is not finite'
        return ran, stopped


class PythonPeriods(_Runner):
    """The reference: the same periods in Python (law.py, loop.py), as RobotLoop.step runs them
    (MujocoRobot.read, the hand, ControlLoop.receive, MujocoRobot.write), recorded alike."""

    class _Capture(Outputs):
        """The loop's outputs, with command and virtual_leader also written into the record."""

        def __init__(self, inner: Outputs):
            self.inner, self.row = inner, None

        def command(self, role, stamp_ns, force, observer):
            self.inner.command(role, stamp_ns, force, observer)
            if self.row is not None:
                self.row[COLUMN[f'{role}_command']] = force
                if observer is not None:
                    self.row[COLUMN[f'{role}_motion_position']] = observer.position
                    self.row[COLUMN[f'{role}_motion_velocity']] = observer.velocity
                    self.row[COLUMN[f'{role}_motion_external_force']] = observer.external_force

        def virtual_leader(self, stamp_ns, position, velocity, force):
            self.inner.virtual_leader(stamp_ns, position, velocity, force)
            if self.row is not None:
                self.row[COLUMN['virtual_leader_position']] = position
                self.row[COLUMN['virtual_leader_velocity']] = velocity
                self.row[COLUMN['virtual_leader_force']] = force

        def cache_command(self, role, stamp_ns, force):
            self.inner.cache_command(role, stamp_ns, force)

        def zero_force(self, role):
            self.inner.zero_force(role)

        def status_changed(self):
            self.inner.status_changed()

        def replay_feedback(self, replay):
            self.inner.replay_feedback(replay)

        def replay_ended(self, outcome):
            self.inner.replay_ended(outcome)

        def event(self, kind, message):
            self.inner.event(kind, message)

    def _run(self, mode, n, hand, now, stamps, record):
        loop, robots, law = self.loop, self.robots, self.loop.law
        capture = self._Capture(loop.out)
        loop.out = capture
        scratch = np.empty(N_COLUMNS)
        try:
            for k in range(n):
                row = scratch if record is None else record[k]
                row[COLUMN['virtual_leader_position'].start:
                    COLUMN['virtual_leader_force'].stop] = np.nan
                readings = {}
                for role in ROLES:
                    reading = robots[role].read()
                    if not reading.finite:
                        return k, f'the {role} reading is not finite'
                    readings[role] = reading
                    row[COLUMN[f'{role}_position']] = reading.position
                    row[COLUMN[f'{role}_velocity']] = reading.velocity
                    row[COLUMN[f'{role}_external_force']] = reading.external_force
                leader = readings['leader']
                stamps[k] = leader.stamp_ns
                row[COLUMN['hand_problem']] = 0
                if hand is not None:
                    plan = hand.samples[k]
                    force = hand.impedance.force(plan[:3], plan[3:6], plan[6], leader.position,
                                                 leader.velocity)
                    row[COLUMN['hand_problem']] = PROBLEM_CODES[robots['leader'].set_hand(force)]
                    row[COLUMN['hand_force']] = force
                else:
                    row[COLUMN['hand_force']] = robots['leader'].hand
                capture.row = row
                if mode == C_HOLD:
                    for role in ROLES:
                        capture.command(role, leader.stamp_ns,
                                        law.step_released(role, readings[role].position),
                                        law.observer(role))
                else:
                    for role in ROLES:
                        loop.receive(role, leader.stamp_ns, readings[role].position, now)
                    answers = {r: row[COLUMN[f'{r}_command']].copy() for r in ROLES}
                capture.row = None
                sat = law.last_saturation
                row[COLUMN['saturation']] = (SAT_FORCE * sat.force + SAT_WORKSPACE * sat.workspace
                                             + SAT_ENVELOPE * sat.envelope)
                if mode == C_HOLD:
                    answers = {r: row[COLUMN[f'{r}_command']].copy() for r in ROLES}
                for role in ROLES:
                    problem = robots[role].write(answers[role])
                    row[COLUMN[f'{role}_command_problem']] = PROBLEM_CODES[problem]
            return n, ''
        finally:
            loop.out = capture.inner

    def _bookkeeps(self, mode: int) -> bool:
        """ControlLoop.receive did the bookkeeping, but of the hold's periods (no receive)."""
        return mode == C_HOLD

    def _after_chunk(self, mode: int) -> None:
        """ControlLoop.step_follower ran advance_replay every period."""


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args != ['--build']:
        print('usage: python -m mo2mo_ros.control.compiled --build', file=sys.stderr)
        return 2
    try:
        path = build()
        load()
    except RuntimeError as error:
        print(f'mo2mo_ros.control: {error}', file=sys.stderr)
        return 1
    warnings = build_log().strip()
    if warnings:
        print(f'mo2mo_ros.control: {SOURCE.name} built with warnings (fix them):\n{warnings}',
              file=sys.stderr)
    print(path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
