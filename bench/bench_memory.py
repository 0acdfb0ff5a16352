"""Memory of the bounded reads (issue 29, item 8): a replay's and a translation's bag read, and
what the controller holds to replay it, as peak RSS per hour of motion.

    source scripts/setup.sh && python bench/bench_memory.py [--seconds 600] [--rate 1000]
                                                            [--phases legacy,read,replay]

ROS-free. A synthetic leader motion of --seconds at --rate Hz (the control period's rate) is
written as a bag with the project's own writer (bags.write_motion, what the translator
writes and the controller replays), then each phase runs in a fresh process that reports its
peak RSS (VmHWM, reset after its imports; resource.getrusage where there is none) above what it
held after its imports:
  legacy  the read before issue 29, kept here as the baseline: the mcap library's
          iter_messages(log_time_order=False), which queues every chunk's messages before it
          yields one, and the samples kept as lists of Python objects
  read    bags.read_motion as the controller and the translator call it (max_duration set):
          one chunk at a time, decoded into preallocated numpy columns
  replay  read, then prepare_trajectory and build_replay_plan: what the controller holds from
          the goal to the start of a replay (the plan's arrays)
  play    replay, then the plan stepped to its end as the control loop steps it each period
          (limited_sample, record_error with the follower on the reference, advance): what it
          holds by the end of the replay
  translate  read as the translator node reads (legacy_translate: with the legacy read),
          translated by a generator of the shipped config (untrained: memory does not depend
          on the weights) and written as a bag (bags.write_motion): what the translator
          holds for one request
Reports MB above the baseline, bytes per message, MB per hour of motion at --rate, and the
seconds each took. --keep: keep the bag (its folder is printed) to rerun with --bag.
"""
from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PHASES = ('legacy', 'read', 'replay', 'play', 'legacy_translate', 'translate')


def rss_mb() -> float:
    """Peak resident set size of this process since reset_peak() [MB]: VmHWM (Linux), else
    resource.getrusage's ru_maxrss (the peak since the start)."""
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def reset_peak() -> None:
    """Start the peak RSS afresh at the current RSS (Linux >= 4.0: clear_refs 5), so that what
    the imports took and gave back does not hide the phase's own peak."""
    try:
        Path('/proc/self/clear_refs').write_text('5')
    except OSError:
        pass


def make_bag(path: Path, seconds: float, rate: float) -> int:
    """A leader motion of `seconds` at `rate` Hz, plausible for a replay (slow strokes within the
    workspace, 1-2 N down), written in blocks so that building it costs little memory."""
    import numpy as np
    from mo2mo_ros.core.motion import Motion
    from mo2mo_ros.bags import write_motion
    n = int(seconds * rate) + 1
    t = np.arange(n) / rate
    position = np.c_[0.02 * np.sin(0.5 * t), 0.02 * np.sin(0.3 * t), 0.002 + 0.001 * np.cos(t)]
    force = np.c_[0.1 * np.sin(t), 0.1 * np.cos(t), 1.5 + 0.5 * np.sin(0.7 * t)]
    write_motion(path, Motion(t, position, force, {'skill': 'generated', 'task': 'bench'}))
    return n


def legacy_read(bag, topic: str, max_duration: float):
    """read_motion as it was before issue 29 (the baseline): mcap's iter_messages and lists."""
    import numpy as np
    from mcap.reader import make_reader
    from mo2mo_ros.bags import decode_robot_state, read_metadata
    from mo2mo_ros.core.motion import Motion
    info = read_metadata(bag)
    stamps, rows = [], []
    for name in info['relative_file_paths']:
        with open(Path(bag) / Path(name).name, 'rb') as stream:
            reader = make_reader(stream, validate_crcs=True)
            for _s, _c, message in reader.iter_messages(topics=[topic], log_time_order=False):
                stamp, values = decode_robot_state(message.data)
                stamps.append(stamp)
                rows.append(values)
    stamps = np.asarray(stamps, dtype=np.int64)
    rows = np.asarray(rows)
    return Motion((stamps - stamps[0]) * 1e-9, rows[:, 0:3], rows[:, 6:9],
                  {'start_time_ns': int(stamps[0])})


def untrained_translator(folder: Path):
    """A Translator of the shipped GAN config, untrained (as bench_gan.py makes one)."""
    from mo2mo_ros.translators.gan.checkpoint import save_checkpoint
    from mo2mo_ros.translators.gan.config import load_config
    from mo2mo_ros.translators.gan.dataset import Normaliser
    from mo2mo_ros.translators.gan.model import Pix2Pix1d
    from mo2mo_ros.translators.gan.translate import Translator
    from mo2mo_ros.core.windowing import MinMax
    import torch
    torch.set_num_threads(1)
    config = load_config()
    model = Pix2Pix1d(config, 'cpu')
    bounds = MinMax([-0.1, -0.1, -0.01, -2, -2, 0], [0.1, 0.1, 0.03, 2, 2, 4])
    normaliser = Normaliser(('input',) * 3 + (config.effective_force_scaling,) * 3, bounds,
                            force_frame=config.force_frame, rate_hz=config.sample_rate_hz)
    path = folder / f'untrained_{time.time_ns()}.safetensors'
    save_checkpoint(path, config, normaliser, model.netG)
    return Translator.load(path, 'cpu')


def child(phase: str, bag: str, max_duration: float) -> None:
    """One phase in this (fresh) process: print its figures as JSON."""
    import gc
    from mo2mo_ros.bags import read_motion
    from mo2mo_ros.core.motion import CONTROL_PERIOD
    from mo2mo_ros.core.names import LEADER_MOTION
    from mo2mo_ros.core.replay import TrajectoryLimits, build_replay_plan, prepare_trajectory
    translator = untrained_translator(Path(bag).parent) if phase.endswith('translate') else None
    gc.collect()
    reset_peak()
    baseline = rss_mb()
    t0 = time.perf_counter()
    if phase.startswith('legacy'):
        motion = legacy_read(bag, LEADER_MOTION, max_duration)
        phase = phase.removeprefix('legacy').strip('_') or 'read'
    else:
        motion = read_motion(bag, LEADER_MOTION, max_duration=max_duration)
    read_s = time.perf_counter() - t0
    samples = len(motion)
    held = {}
    if phase in ('replay', 'play'):   # as the controller does: the read motion only until the
        period = CONTROL_PERIOD       # trajectory is prepared, that only until the plan is built
        limits = TrajectoryLimits(workspace_min=[-0.1, -0.1, -0.005], workspace_max=[0.1, 0.1, 0.1])
        start = motion.position[0].copy()   # not a view: it would keep the motion
        prepared = prepare_trajectory(motion, period, limits)
        del motion
        held['plan'] = build_replay_plan(prepared, start, period, limits=limits, prepared=True)
        del prepared
    elif phase == 'translate':
        from mo2mo_ros.bags import write_motion
        translated = translator.translate(motion)
        write_motion(Path(bag).parent / f'translated_{time.time_ns()}', translated,
                     start_time_ns=motion.labels['start_time_ns'])
        held['motion'], held['translated'] = motion, translated
    else:
        held['motion'] = motion
    if phase == 'play':
        plan = held['plan']
        while not plan.done:
            p, _v, f = plan.limited_sample(limits.max_speed, period)
            plan.record_error(p, -f)
            plan.advance()
        held['rms'] = plan.rms_errors()
    print(json.dumps({'samples': samples, 'baseline_mb': baseline,
                      'peak_mb': rss_mb(), 'read_s': read_s,
                      'total_s': time.perf_counter() - t0}))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=600.0,
                        help='motion length [s] (default %(default)s: replay_max_duration; its '
                             'ceiling is 3600, the translator\'s 1800)')
    parser.add_argument('--rate', type=float, default=1000.0, help='samples/s (default %(default)s)')
    parser.add_argument('--phases', default=','.join(PHASES), help='comma-separated, of ' +
                        ', '.join(PHASES))
    parser.add_argument('--bag', type=Path, help='an existing bag (made by --keep) instead')
    parser.add_argument('--keep', action='store_true', help='keep the bag it made')
    parser.add_argument('--child', nargs=3, metavar=('PHASE', 'BAG', 'MAX_DURATION'),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        child(args.child[0], args.child[1], float(args.child[2]))
        return 0
    phases = [p for p in args.phases.split(',') if p]
    unknown = set(phases) - set(PHASES)
    if unknown:
        parser.error(f'unknown phase {", ".join(sorted(unknown))}: use {", ".join(PHASES)}')
    folder = None
    if args.bag is None:
        folder = Path(tempfile.mkdtemp(prefix='bench_memory_'))
        bag = folder / 'long'
        t0 = time.perf_counter()
        n = make_bag(bag, args.seconds, args.rate)
        print(f'bag of {args.seconds:g} s at {args.rate:g} Hz ({n:,} messages, '
              f'{sum(p.stat().st_size for p in bag.iterdir()) / 1e6:.0f} MB) written in '
              f'{time.perf_counter() - t0:.1f} s: {bag}')
    else:
        bag = args.bag
    hours = args.seconds / 3600
    print(f'{"phase":<16} {"samples":>10} {"peak - baseline":>16} {"B/message":>10} '
          f'{"MB/hour":>9} {"read":>8} {"total":>8}')
    try:
        for phase in phases:
            out = subprocess.run([sys.executable, __file__, '--child', phase, str(bag),
                                  str(args.seconds + 1)], capture_output=True, text=True,
                                 check=True).stdout
            r = json.loads(out.strip().splitlines()[-1])
            grown = r['peak_mb'] - r['baseline_mb']
            print(f'{phase:<16} {r["samples"]:>10,} {grown:>13,.0f} MB '
                  f'{grown * 2**20 / r["samples"]:>10,.0f} {grown / hours:>9,.0f} '
                  f'{r["read_s"]:>7.1f}s {r["total_s"]:>7.1f}s')
    finally:
        if folder is not None and not args.keep:
            shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
