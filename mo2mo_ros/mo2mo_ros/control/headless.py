"""Headless trial recording: the composed loop's periods (control/compiled.py) without a graph,
each trial planned as the operator node plans it and written as the recorder writes it (issue 31,
"one physics").

    from mo2mo_ros.control.headless import LoopSetup, TrialSpec, record_trials
    record_trials([TrialSpec.of(t) for t in trials], Path('bags'), jobs=2)   # client.console.Trial
    record_trial(TrialSpec.of(trial), setup, Path('bags/x'))                 # one, in this process

A trial, from fresh robots and a fresh loop built from the graph's own parameters files
(config/: control_period, sim_leader, sim_follower, bilateral_controller, operator; LoopSetup),
in bilateral mode as `record_trials` of the console sets it:

1. SETTLE_S at rest, not recorded (the graph's loop runs seconds before its first recording);
2. LEAD_IN_S recorded at rest, the hand's force zero (a fresh graph's first trial: the operator
   holds nothing before its first writing). In the graph this stretch is a wall-time race (the
   recorder's ~/start, its subscriptions matching one by one, the goal, the plan): 0.3-0.4 s of
   /motion/leader before the plan in a graph bag on an idle host;
3. the plan (operator.planner.plan_writing with the operator node's origin, size and rest, from
   the leader's last reading, the counterpart's task through trial_task), its first period the
   plan's t = 0 and its last the first period at or past its duration, as OperatorNode.hand_force
   and track_writing run it;
4. TAIL_S recorded with the hand holding the leader where the plan's last period read it (the
   operator's hold_between_trials; the graph's tail is the result's and the stop's round trips,
   0.02-0.03 s in lockstep on an idle host).

The periods run in batches through CompiledPeriods (PythonPeriods, the reference, with
runner='python': the same samples to 1e-9). The sensor noise: the sims' sensor_seed (leader 1,
follower 2) mixed with the trial's bag name (trial_seed), so that a trial's bag is the same
whichever trials ran before it, in any order or process (the graph draws one stream across its
trials in their order). Without sensor noise (ideal_sensors) a trial's bag equals the graph's
message by message, the graph's stamps shifted by how long its loop ran before (test_headless);
with it, they differ by the noise's size (docs/robot_loop.md, "Headless recording", says why).
The bag: what the recorder records from the loop, with its topic names, types, QoS and labels
(custom_data: skill, task, trial, then Trial.labels()), every period's messages stamped with
the period's stamp (as the loop stamps them), log and publish time that stamp too (no wall
clock: the same trial gives the same bag, message by message):
/leader/state, /follower/state, /clock, /leader/hand_wrench, /leader/command, /motion/leader,
/follower/command, /motion/follower, /motion/virtual_leader (none in bilateral, as the graph's).
Not written: /tf, /tf_static, the robot descriptions and joint_states (for viewers, read by no
tool of this package).

A bag is written under <bags>/../.<bags name>.partial/<name> and renamed into <bags>/<name> once
its writer has closed it: a run interrupted (an error, Ctrl-C, a killed worker) leaves no bag in
<bags>, and its partial folder is removed by the next run. record_trials runs the trials on
`jobs` worker processes (spawned; Ctrl-C stops them, finished bags kept), skipping every trial
whose bag is complete (bags.bag_is_complete), as console.record_trials does: resumable.

ROS-free: no rclpy (the parameters files are read as YAML, the messages encoded here, CDR as
rclpy serializes them).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
import functools
import math
import multiprocessing
import os
from pathlib import Path
import queue
import shutil
import signal
import struct
import threading
import time
import zlib

import numpy as np
import yaml

from mo2mo_ros.bags import BagWriter, ROBOT_STATE_TYPE, bag_cut_short, bag_is_complete, qos_profile
from mo2mo_ros.characters import find_character, load_characters
from mo2mo_ros.control import compiled
from mo2mo_ros.control.compiled import COLUMN, CompiledPeriods, PythonPeriods, HandInput, \
    hand_samples
from mo2mo_ros.core import paths
from mo2mo_ros.control.law import BilateralController, ControllerConfig
from mo2mo_ros.control.loop import BILATERAL, ControlLoop
from mo2mo_ros.core.names import (COMMAND, FOLLOWER, HAND_WRENCH, LEADER, ROLES, STATE,
                                  VIRTUAL_LEADER, motion_topic, profile_key, robot_topic)
from mo2mo_ros.core.progress import progress_bar, progress_line
from mo2mo_ros.core.replay import TrajectoryLimits
from mo2mo_ros.operator.hand import HandImpedance
from mo2mo_ros.operator.planner import plan_writing, trial_task
from mo2mo_ros.operator.profiles import load_profiles
from mo2mo_ros.robots import MUJOCO, PaperContact, SensorConfig, make_robot

#: [s] at rest before the recording (not recorded), recorded at rest before the plan, and
#: recorded after it with the hand holding
SETTLE_S, LEAD_IN_S, TAIL_S = 0.5, 0.3, 0.2
#: periods a run call takes at most (a record is 464 bytes a period)
BATCH_PERIODS = 4000
RUNNERS = {'compiled': CompiledPeriods, 'python': PythonPeriods}

#: the parameters files of the graph's components (nodes/motion_copy_system.py's COMPONENTS)
PERIOD_FILE = 'control_period.yaml'
FILES = {'leader': ('sim_leader.yaml', 'leader/sim_robot'),
         'follower': ('sim_follower.yaml', 'follower/sim_robot'),
         'controller': ('bilateral_controller.yaml', 'bilateral_controller'),
         'operator': ('operator.yaml', 'operator')}


def log(text: str) -> None:
    print(f'[headless] {text}', flush=True)


# --- the graph's parameters, ROS-free ---------------------------------------------------------
def file_values(path: Path, node: str) -> dict:
    """What a parameters file sets for `node` ('leader/sim_robot', 'operator'): its '/**'
    section, then the sections whose key ends with the node's name (as rcl matches the shipped
    '/**/leader/sim_robot' keys). ValueError naming the file when it has none."""
    try:
        sections = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f'parameters file {path}: {error}') from None
    keys = [k for k in sections if k == '/**'] + [
        k for k in sections if k != '/**' and ('/' + k.strip('/')).endswith('/' + node)]
    values = {}
    for key in keys:
        values.update((sections[key] or {}).get('ros__parameters') or {})
    return values


@dataclass
class LoopSetup:
    """The graph's configuration of the loop, the operator's characters and profiles: from the
    parameters files of config_dir (default: the package's, core/paths.config_dir), as the
    graph's nodes read them. A value a file leaves out is the core class's default."""
    period: float
    sims: dict          # {role: parameters}
    controller: dict
    operator: dict
    config_dir: str = ''

    @classmethod
    def from_config_dir(cls, config_dir=None) -> 'LoopSetup':
        folder = paths.config_dir() if config_dir is None else Path(config_dir)
        missing = [name for name, _ in FILES.values() if not (folder / name).is_file()]
        if missing:
            raise FileNotFoundError(f'parameters files {missing} not found in {folder}')
        period_file = folder / PERIOD_FILE
        period = (file_values(period_file, '*').get('control_period') if period_file.is_file()
                  else None)
        values = {key: file_values(folder / name, node) for key, (name, node) in FILES.items()}
        period = float(period if period is not None else values['controller'].get(
            'control_period', ControllerConfig().period))
        return cls(period, {r: values[r] for r in ROLES}, values['controller'],
                   values['operator'], str(folder))

    # the robots, as nodes/sim_robot.py builds them
    def robots(self, noise_key: str = '') -> dict:
        out = {}
        for role in ROLES:
            v = self.sims[role]
            defaults = SensorConfig()
            paper = PaperContact(**{f.name: float(v[f'paper_{f.name}'])
                                    for f in fields(PaperContact) if f'paper_{f.name}' in v})
            sensors = SensorConfig(
                encoder_resolution=float(v.get('encoder_resolution', defaults.encoder_resolution)),
                encoder_noise=float(v.get('encoder_noise', defaults.encoder_noise)),
                force_noise=float(v.get('force_noise', defaults.force_noise)),
                seed=trial_seed(int(v.get('sensor_seed', defaults.seed)), noise_key))
            kwargs = {} if 'max_hand_force' not in v else {
                'max_hand_force': float(v['max_hand_force'])}
            out[role] = make_robot(MUJOCO, role, self.period, home=v.get('home'), paper=paper,
                                   sensors=None if v.get('ideal_sensors') else sensors, **kwargs)
        return out

    # the law and the loop, as nodes/bilateral_controller.py builds them
    def loop(self) -> ControlLoop:
        v = self.controller
        names = {f.name: 'control_period' if f.name == 'period' else f.name
                 for f in fields(ControllerConfig)}
        settings = {name: v[key] for name, key in names.items() if key in v}
        settings['period'] = self.period
        config = ControllerConfig.from_dict(settings)
        own = {k: v[k] for k in ('watchdog_periods', 'hold_timeout', 'stall_timeout',
                                 'ready_periods', 'sync_duration', 'ease_out_lift') if k in v}
        limits = {k: v[f'replay_{k}'] for k in ('max_force', 'max_speed', 'max_acceleration')
                  if f'replay_{k}' in v}
        return ControlLoop(BilateralController(config), tuple(v.get('robots', ROLES)),
                           v.get('sync_mode', 'lockstep'),
                           replay_limits=TrajectoryLimits(workspace_min=config.workspace_min,
                                                          workspace_max=config.workspace_max,
                                                          **limits), **own)


def trial_seed(seed: int, key: str) -> int:
    """A sensor's noise seed for the trial named `key`: `seed` itself for '' (the graph's), else
    seed and key mixed (numpy's SeedSequence over the seed and the key's CRC-32)."""
    if not key:
        return seed
    mixed = np.random.SeedSequence([seed, zlib.crc32(key.encode())])
    return int(mixed.generate_state(1, np.uint32)[0])


# --- the trial ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrialSpec:
    """One trial as the operator's ~/write goal and the recorder's ~/start give it, ROS-free:
    TrialSpec.of(client.console.Trial)."""
    bag_name: str
    character: str
    skill: str
    seed: int
    labels: tuple                 # the bag's custom_data, (key, value) in the recorder's order
    task_skill: str = ''          # a counterpart: the skill of the trial whose task it writes
    task_seed: int = 0

    @classmethod
    def of(cls, trial) -> 'TrialSpec':
        """From a client.console.Trial (its goal() and labels(), as write_trial sends them)."""
        labels = dict(trial.labels())
        custom = {'skill': labels.pop('skill'), 'task': trial.character}
        if trial.number >= 0:
            custom['trial'] = str(trial.number)
        custom = {k: v for k, v in custom.items() if v != ''}
        custom.update(labels)
        of = trial.counterpart_of
        return cls(trial.bag_name, trial.character, trial.skill, int(trial.seed),
                   tuple(custom.items()), of.skill if of is not None else '',
                   int(of.seed) if of is not None else 0)


@functools.lru_cache(maxsize=4)
def _characters(path):
    return load_characters(path)


@functools.lru_cache(maxsize=4)
def _profiles(path):
    return load_profiles(path)


def plan_trial(spec: TrialSpec, setup: LoopSetup, start, characters=None, profiles=None):
    """The plan and the profile OperatorNode.start_writing makes of this goal, the leader at
    `start`."""
    op = setup.operator
    characters = _characters(op.get('characters_file') or None) if characters is None \
        else characters
    profiles = _profiles(op.get('profiles_file') or None) if profiles is None else profiles
    size = float(op.get('size', 0.08))
    profile = profiles[profile_key(spec.skill)]
    character = find_character(spec.character, characters)
    task = (trial_task(character, profiles[profile_key(spec.task_skill)], spec.task_seed, size)
            if spec.task_skill else None)
    plan = plan_writing(character, profile, seed=spec.seed, origin=op.get('origin', (0.10, 0.10)),
                        size=size, rest=op.get('rest'), start=np.asarray(start, float), task=task)
    return plan, profile


def plan_periods(duration: float, period_ns: int) -> int:
    """Periods the operator writes a plan of `duration` [s]: from t = 0 to the first period at
    or past its end, both included (OperatorNode.track_writing: plan_time >= duration ends it)."""
    k = max(0, int(math.ceil(duration / (period_ns * 1e-9))) - 2)
    while (k * period_ns) * 1e-9 < duration:
        k += 1
    return k + 1


@dataclass
class TrialRecord:
    """What a headless trial ran: every recorded period's stamp [ns] and record row
    (compiled.RECORD_COLUMNS), the plan's first and last recorded index, its duration."""
    stamps: np.ndarray
    record: np.ndarray
    plan_start: int
    plan_end: int
    plan_duration: float
    labels: dict = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        return self.record[:, COLUMN[name]]


def run_trial(spec: TrialSpec, setup: LoopSetup | None = None, runner: str = 'compiled',
              characters=None, profiles=None) -> TrialRecord:
    """Run one trial headless (module docstring: settle, lead-in, plan, tail)."""
    setup = LoopSetup.from_config_dir() if setup is None else setup
    if runner not in RUNNERS:
        raise ValueError(f'runner must be one of {sorted(RUNNERS)}, not {runner!r}')
    robots = setup.robots(spec.bag_name)
    loop = setup.loop()
    loop.set_mode(BILATERAL)
    periods = RUNNERS[runner](loop, robots)
    period_ns = loop.period_ns
    stamps, rows = [], []
    now = [0.0]   # the steady clock the loop hears the states at: sim time, not the wall's

    def run(n: int, hand_rows=None, impedance=None, keep: bool = True) -> None:
        done = 0
        while done < n:
            size = min(BATCH_PERIODS, n - done)
            hand = None if hand_rows is None else HandInput(impedance,
                                                            hand_rows[done:done + size])
            result = periods.run(size, hand=hand, now=now[0], record=keep)
            if result.stopped or result.periods != size:
                raise RuntimeError(f'trial {spec.bag_name}: the loop stopped after '
                                   f'{done + result.periods} periods: {result.stopped}')
            now[0] = result.stamps[-1] * 1e-9
            if keep:
                stamps.append(result.stamps)
                rows.append(result.record)
            done += size

    def periods_of(seconds: float) -> int:
        return int(round(seconds / setup.period))

    run(periods_of(SETTLE_S), keep=False)
    run(periods_of(LEAD_IN_S))
    plan_start = sum(len(s) for s in stamps)
    leader = rows[-1][-1, COLUMN['leader_position']].copy()  # the operator's leader_position
    plan, profile = plan_trial(spec, setup, leader, characters, profiles)
    impedance = HandImpedance.from_profile(profile)
    start_ns = robots[LEADER].stamp_ns
    n_plan = plan_periods(plan.duration, period_ns)
    at = start_ns + period_ns * np.arange(n_plan, dtype=np.int64)
    run(n_plan, hand_samples(plan, start_ns, at), impedance)
    plan_end = plan_start + n_plan - 1
    held = rows[-1][-1, COLUMN['leader_position']]   # where the plan's last period read it
    n_tail = periods_of(TAIL_S)
    hold = np.tile(np.concatenate([held, np.zeros(4)]), (n_tail, 1))
    run(n_tail, hold, impedance)
    all_stamps = np.concatenate(stamps)
    if not np.array_equal(all_stamps[plan_start:plan_end + 1], at):
        raise RuntimeError('the plan\'s periods are not stamped as it was sampled (a bug)')
    return TrialRecord(all_stamps, np.concatenate(rows), plan_start, plan_end, plan.duration,
                       dict(spec.labels))


# --- messages, CDR as rclpy serializes them ------------------------------------------------------
CDR_LE = b'\x00\x01\x00\x00'
_TIME = struct.Struct('<iI')


def _split_ns(stamp_ns: int) -> tuple[int, int]:
    return divmod(int(stamp_ns), 1_000_000_000)


class StampedDoubles:
    """A message of a std_msgs/Header then only float64s (RobotState: 9, RobotCommand: 3,
    WrenchStamped: 6), for one frame_id: pack(stamp_ns, values) -> CDR bytes."""

    def __init__(self, frame_id: str, count: int):
        frame = frame_id.encode() + b'\0'
        self.frame = struct.pack('<I', len(frame)) + frame
        used = 8 + len(self.frame)                      # after the encapsulation header
        self.pad = b'\0' * ((-used) % 8)
        self.values = struct.Struct(f'<{count}d')

    def pack(self, stamp_ns: int, values) -> bytes:
        return (CDR_LE + _TIME.pack(*_split_ns(stamp_ns)) + self.frame + self.pad
                + self.values.pack(*values))

    def pack_many(self, stamps: np.ndarray, values: np.ndarray) -> list[bytes]:
        """pack() of every row at once: (n,) stamps [ns], (n, count) values."""
        count = self.values.size // 8
        layout = np.dtype([('head', 'V4'), ('sec', '<i4'), ('nanosec', '<u4'),
                           ('frame', f'V{len(self.frame) + len(self.pad)}'),
                           ('values', '<f8', (count,))])
        n = len(stamps)
        out = np.empty(n, layout)
        out['head'] = np.void(CDR_LE)
        sec, nanosec = np.divmod(np.asarray(stamps, np.int64), 1_000_000_000)
        out['sec'], out['nanosec'] = sec, nanosec
        out['frame'] = np.void(self.frame + self.pad)
        out['values'] = values
        blob, size = out.tobytes(), layout.itemsize
        return [blob[k * size:(k + 1) * size] for k in range(n)]


def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock (period_messages packs them all at once, the same bytes)."""
    return CDR_LE + _TIME.pack(*_split_ns(stamp_ns))


CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
COMMAND_TYPE = 'mo2mo_msgs/msg/RobotCommand'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'


def _abs(name: str) -> str:
    return '/' + name.lstrip('/')


#: (topic, type, frame_id, record columns) in the order a period's messages are written (as
#: nodes/robot_loop.py publishes them); columns None: /clock
TOPICS = (
    (_abs(robot_topic(LEADER, STATE)), ROBOT_STATE_TYPE, LEADER,
     ('leader_position', 'leader_velocity', 'leader_external_force')),
    (_abs(robot_topic(FOLLOWER, STATE)), ROBOT_STATE_TYPE, FOLLOWER,
     ('follower_position', 'follower_velocity', 'follower_external_force')),
    ('/clock', CLOCK_TYPE, '', None),
    (_abs(robot_topic(LEADER, HAND_WRENCH)), WRENCH_TYPE, LEADER, ('hand_force',)),
    (_abs(robot_topic(LEADER, COMMAND)), COMMAND_TYPE, '', ('leader_command',)),
    (_abs(motion_topic(LEADER)), ROBOT_STATE_TYPE, LEADER,
     ('leader_motion_position', 'leader_motion_velocity', 'leader_motion_external_force')),
    (_abs(robot_topic(FOLLOWER, COMMAND)), COMMAND_TYPE, '', ('follower_command',)),
    (_abs(motion_topic(FOLLOWER)), ROBOT_STATE_TYPE, FOLLOWER,
     ('follower_motion_position', 'follower_motion_velocity', 'follower_motion_external_force')),
    (_abs(motion_topic(VIRTUAL_LEADER)), ROBOT_STATE_TYPE, VIRTUAL_LEADER,
     ('virtual_leader_position', 'virtual_leader_velocity', 'virtual_leader_force')),
)
#: what the graph's publishers offer, as the recorder writes it
OFFERED_QOS = [qos_profile(history='unknown', depth=0)]


def period_messages(stamps: np.ndarray, record: np.ndarray):
    """(topic, stamp_ns, CDR bytes) of every recorded period, period by period in TOPICS order;
    the virtual leader only in the periods it has (finite: motion copy)."""
    n = len(stamps)
    per_topic = []
    for topic, type_name, frame, columns in TOPICS:
        if columns is None:
            clock = np.empty(n, np.dtype([('head', 'V4'), ('sec', '<i4'), ('nanosec', '<u4')]))
            clock['head'] = np.void(CDR_LE)
            clock['sec'], clock['nanosec'] = np.divmod(stamps.astype(np.int64), 1_000_000_000)
            blob = clock.tobytes()
            per_topic.append((topic, [blob[k * 12:(k + 1) * 12] for k in range(n)], None))
            continue
        values = np.concatenate([record[:, COLUMN[c]] for c in columns], axis=1)
        if type_name == WRENCH_TYPE:
            values = np.concatenate([values, np.zeros((n, 3))], axis=1)   # the torque
        keep = None
        if topic.endswith(VIRTUAL_LEADER):
            keep = np.isfinite(values).all(axis=1)
            if not keep.any():
                continue
        packer = StampedDoubles(frame, values.shape[1])
        per_topic.append((topic, packer.pack_many(stamps, np.nan_to_num(values)), keep))
    for k, stamp in enumerate(stamps.tolist()):
        for topic, messages, keep in per_topic:
            if keep is None or keep[k]:
                yield topic, stamp, messages[k]


def write_bag(path: Path, trial: TrialRecord, compression: str = 'none') -> Path:
    """The trial's bag at `path` (which must not exist), its labels the recorder's."""
    with BagWriter(path, compression=compression, custom_data=trial.labels) as bag:
        for topic, type_name, _, _ in TOPICS:
            bag.add_topic(topic, type_name, OFFERED_QOS)
        for topic, stamp, data in period_messages(trial.stamps, trial.record):
            bag.write(topic, data, stamp, stamp)
    return Path(path)


def staging_dir(bags: Path) -> Path:
    """Where bags are written before they are complete: beside `bags`, never inside it (a
    reader of <bags> finds no half-written bag)."""
    bags = Path(bags)
    return bags.parent / f'.{bags.name}.partial'


def record_trial(spec: TrialSpec, bags: Path, setup: LoopSetup | None = None,
                 runner: str = 'compiled', compression: str = 'none') -> dict:
    """Record one trial into <bags>/<bag name> (staged, then renamed: module docstring); what
    it took: {'bag', 'periods', 'sim_s', 'wall_s', 'plan_s'}."""
    t0 = time.monotonic()
    bags = Path(bags)
    final = bags / spec.bag_name
    if final.exists():
        raise FileExistsError(f'bag {final} exists already: remove it to record it again')
    trial = run_trial(spec, setup, runner)
    staging = staging_dir(bags) / spec.bag_name
    if staging.exists():
        shutil.rmtree(staging)
    staging.parent.mkdir(parents=True, exist_ok=True)
    bags.mkdir(parents=True, exist_ok=True)
    try:
        write_bag(staging, trial, compression)
        os.rename(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    finally:
        try:
            staging.parent.rmdir()   # when no other trial is being written there
        except OSError:
            pass
    n = len(trial.stamps)
    return {'bag': spec.bag_name, 'periods': n, 'sim_s': n * setup_period(setup),
            'wall_s': time.monotonic() - t0, 'plan_s': trial.plan_duration}


def setup_period(setup: LoopSetup | None) -> float:
    return (LoopSetup.from_config_dir() if setup is None else setup).period


# --- a batch on worker processes ------------------------------------------------------------------
def _worker(tasks, results) -> None:
    """A worker process: record the trials of `tasks` until None, each one's dict (or its
    error, said) into `results`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent stops them (Workers.stop)
    while (job := tasks.get()) is not None:
        try:
            results.put(('done', _record_job(job)))
        except BaseException as error:  # noqa: BLE001 - said in the parent, which stops
            results.put(('error', f'{job[0].bag_name}: {type(error).__name__}: {error}'))


class Workers:
    """`jobs` spawned processes recording `work` (record_trial's arguments) from one queue:
    results() yields each trial's dict as it ends, raises a trial's error (RuntimeError naming
    the trial) and a worker's death (killed, out of memory, a failed start) instead of waiting
    for it forever (multiprocessing.Pool would); stop() terminates them."""

    #: [s] how often results() looks at the workers while it waits
    POLL_S = 0.5

    def __init__(self, jobs: int, work: list):
        context = multiprocessing.get_context('spawn')   # nothing of the parent's threads
        self.tasks, self.answers = context.Queue(), context.Queue()
        self.pending = len(work)
        self.processes = []
        try:
            for k in range(jobs):
                process = context.Process(target=_worker, args=(self.tasks, self.answers),
                                          name=f'headless-{k}', daemon=True)
                process.start()   # a script without `if __name__ == '__main__':` fails here
                self.processes.append(process)
            for job in work:
                self.tasks.put(job)
            for _ in range(jobs):
                self.tasks.put(None)
        except BaseException:
            self.stop()           # and its queue's feeder thread is not waited for at exit
            raise

    def results(self):
        while self.pending:
            try:
                kind, payload = self.answers.get(timeout=self.POLL_S)
            except queue.Empty:
                dead = [p for p in self.processes if p.exitcode not in (None, 0)]
                if dead or all(p.exitcode == 0 for p in self.processes):
                    code = dead[0].exitcode if dead else 0
                    raise RuntimeError(f'a headless recording worker ended (exit code {code}) '
                                       f'with {self.pending} trials unanswered: its log is above'
                                       '; run again to record the rest') from None
                continue
            self.pending -= 1
            if kind == 'error':
                raise RuntimeError(f'headless recording failed: {payload}')
            yield payload

    def close(self) -> None:
        for process in self.processes:
            process.join()

    def stop(self) -> None:
        for process in self.processes:
            if process.is_alive():
                process.terminate()
        for process in self.processes:
            process.join(timeout=10)
        for q in (self.tasks, self.answers):
            q.cancel_join_thread()
            q.close()


def _interrupted(signum, frame):
    raise KeyboardInterrupt(f'signal {signum}')


def _record_job(job) -> dict:
    spec, bags, setup, runner, compression = job
    return record_trial(spec, bags, setup, runner, compression)


def default_jobs() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def to_record(specs, bags: Path, redo: bool = False) -> list:
    """The specs whose bag is missing or incomplete (all of them with redo)."""
    return [s for s in specs if redo or not ((Path(bags) / s.bag_name).exists()
                                             and bag_is_complete(Path(bags) / s.bag_name))]


def record_trials(specs, bags: Path, setup: LoopSetup | None = None, jobs: int | None = None,
                  redo: bool = False, runner: str = 'compiled', compression: str = 'none',
                  say=log) -> list[dict]:
    """Record every spec whose bag is missing or incomplete (an incomplete one, or every one
    with redo, removed first), on `jobs` processes (1: in this one); a line per trial, a bar on
    a terminal. Ctrl-C (KeyboardInterrupt) stops the workers, keeps the finished bags and
    re-raises (SIGTERM too, on the main thread). Returns what each recorded trial took
    (record_trial's dicts), in finishing order. The workers are spawned: a script calling this
    with jobs > 1 keeps its work under `if __name__ == '__main__':` (multiprocessing's rule)."""
    bags = Path(bags)
    setup = LoopSetup.from_config_dir() if setup is None else setup
    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f'jobs must be >= 1, not {jobs}')
    if runner not in RUNNERS:
        raise ValueError(f'runner must be one of {sorted(RUNNERS)}, not {runner!r}')
    specs = list(specs)
    todo = to_record(specs, bags, redo)
    for spec in specs:
        if spec not in todo:
            continue
        path = bags / spec.bag_name
        if path.exists():
            why = bag_cut_short(path) or ('redo' if redo else 'not closed by its writer')
            say(f'{spec.bag_name}: {why}: recording it again')
            shutil.rmtree(path)
    kept = len(specs) - len(todo)
    if kept:
        say(f'{kept} of {len(specs)} bags recorded already, kept')
    if not todo:
        return []
    if runner == 'compiled':
        compiled.load()     # built once here, before the workers load it
    stale = staging_dir(bags)
    if stale.exists():      # a run killed before it could clean up
        shutil.rmtree(stale, ignore_errors=True)
    jobs = min(jobs, len(todo))
    say(f'recording {len(todo)} trials headless ({runner} loop, {jobs} process'
        f'{"es" if jobs > 1 else ""})')
    done: list[dict] = []
    t0 = time.monotonic()
    bar = progress_bar(total=len(todo), desc='headless', unit='trial', leave=False)
    work = [(spec, bags, setup, runner, compression) for spec in todo]
    workers = None
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _interrupted)   # SIGTERM as Ctrl-C
    try:
        if jobs == 1:
            results = map(_record_job, work)
        else:
            workers = Workers(jobs, work)
            results = workers.results()
        for result in results:
            done.append(result)
            bar.update(1)
            progress_line(f'[{len(done)}/{len(todo)}] {result["bag"]}: {result["sim_s"]:.2f} s '
                          f'recorded in {result["wall_s"]:.1f} s wall '
                          f'({result["sim_s"] / max(result["wall_s"], 1e-9):.1f}x real time)')
        if workers is not None:
            workers.close()
            workers = None
    except BaseException:
        if workers is not None:
            workers.stop()
            workers = None
        shutil.rmtree(stale, ignore_errors=True)
        say(f'stopped: {len(done)} of {len(todo)} trials recorded, their bags kept')
        raise
    finally:
        bar.close()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    shutil.rmtree(stale, ignore_errors=True)
    wall = time.monotonic() - t0
    sim = sum(r['sim_s'] for r in done)
    say(f'{len(done)} trials, {sim:.1f} s of loop time, recorded in {wall:.1f} s wall: '
        f'{len(done) / wall:.2f} trials/s, {sim / wall:.1f}x real time on {jobs} process'
        f'{"es" if jobs > 1 else ""}')
    return done
