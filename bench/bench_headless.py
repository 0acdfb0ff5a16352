"""Headless batch recording (control/headless.py) beside the node graph, on the same trials.

    source scripts/setup.sh && python bench/bench_headless.py [--trials 8] [--graph-trials 3]
        [--jobs 2] [--character u4e00]

1. headless: --trials trials of --character (expert and non-expert, seeds 1..) recorded by
   control.headless.record_trials on --jobs processes (the compiled loop; then, with --python,
   the reference loop on the same trials), from no bags: trials/s and x real time (the loop time
   the bags hold over the wall time, worker start-up included);
2. graph: the first --graph-trials of those trials recorded through the node graph as
   `transfer --record-with graph` records them (client.console.record_trials over a Graph; its
   bring-up counted apart): trials/s and x real time of the recording itself.
One row each, and headless / graph. The load average is printed beside them: on 2 shared
cores both figures move with what else runs.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time


def trials(character: str, n: int) -> list:
    from mo2mo_ros.client.console import Trial
    from mo2mo_ros.core.names import SKILLS
    return [Trial(SKILLS[k % 2], k // 2 + 1, character) for k in range(n)]


def bag_seconds(bags: Path, names) -> float:
    from mo2mo_ros.bags import read_motion
    return sum(read_motion(bags / name, '/follower/state').t[-1] for name in names)


def bench_headless(trial_list, folder: Path, jobs: int, runner: str) -> dict:
    from mo2mo_ros.control.headless import TrialSpec, record_trials
    t0 = time.monotonic()
    done = record_trials([TrialSpec.of(t) for t in trial_list], folder, jobs=jobs, runner=runner,
                         say=lambda line: None)
    wall = time.monotonic() - t0
    sim = sum(r['sim_s'] for r in done)
    return {'trials': len(done), 'wall_s': wall, 'sim_s': sim}


def bench_graph(trial_list, folder: Path) -> dict:
    from mo2mo_ros.client.console import console, record_trials
    from mo2mo_ros.client.graph import Graph
    t0 = time.monotonic()
    with console(None, 'bench_headless', ros_signal_handlers=False) as client:
        with Graph(folder, say=lambda line: None) as graph:
            client.wait_ready(graph)
            up = time.monotonic() - t0
            t1 = time.monotonic()
            record_trials(client, trial_list, folder / 'bags', redo=False)
            wall = time.monotonic() - t1
    sim = bag_seconds(folder / 'bags', [t.bag_name for t in trial_list])
    return {'trials': len(trial_list), 'wall_s': wall, 'sim_s': sim, 'bring_up_s': up}


def row(name: str, r: dict) -> str:
    extra = f', bring-up {r["bring_up_s"]:.1f} s apart' if 'bring_up_s' in r else ''
    return (f'{name:<28} {r["trials"]:3d} trials, {r["sim_s"]:6.1f} s of loop time in '
            f'{r["wall_s"]:6.1f} s wall: {r["trials"] / r["wall_s"]:5.2f} trials/s, '
            f'{r["sim_s"] / r["wall_s"]:5.1f}x real time{extra}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=8)
    parser.add_argument('--graph-trials', type=int, default=3)
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--character', default='u4e00')
    parser.add_argument('--python', action='store_true', help='also the reference Python loop')
    args = parser.parse_args(argv)
    trial_list = trials(args.character, args.trials)
    print(f'load average before: {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs')
    results = {}
    with tempfile.TemporaryDirectory(prefix='bench_headless_') as tmp:
        tmp = Path(tmp)
        results[f'headless compiled, {args.jobs} jobs'] = bench_headless(
            trial_list, tmp / 'compiled', args.jobs, 'compiled')
        results['headless compiled, 1 job'] = bench_headless(
            trial_list[:max(1, args.trials // 2)], tmp / 'compiled1', 1, 'compiled')
        if args.python:
            results[f'headless python, {args.jobs} jobs'] = bench_headless(
                trial_list, tmp / 'python', args.jobs, 'python')
        if args.graph_trials:
            results['graph (robot_loop)'] = bench_graph(trial_list[:args.graph_trials],
                                                        tmp / 'graph')
    for name, r in results.items():
        print(row(name, r))
    if args.graph_trials:
        fast = results[f'headless compiled, {args.jobs} jobs']
        graph = results['graph (robot_loop)']
        ratio = (fast['trials'] / fast['wall_s']) / (graph['trials'] / graph['wall_s'])
        print(f'headless / graph: {ratio:.1f}x trials/s')
    print(f'load average after: {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
