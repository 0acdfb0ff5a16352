"""Start-up races: bring the robot loop up N times beside busy processes, each time write a
character with a goal sent before the graph has discovered itself.

    source scripts/setup.sh && python bench/bench_startup.py [--runs 30] [--busy 2]
                                                              [--layouts composed separate]

Each run starts the loop as users do (motion_copy_system, or one process per node as `ros2 run`
starts them), sends the write goal at once (it must wait for its peers, not be refused), waits
for the result (failing fast on a reported stall or a dead process), then stops every process
with SIGINT and checks they exit 0. `--busy` processes spin at 100 % CPU the whole time (on a
2-core machine, two of them take every core). Prints per layout: runs that completed a write and
exited cleanly, and the time from start to the write's result.
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'mo2mo_ros' / 'test'))


def busy() -> None:
    while True:
        pass


def one_run(ros_node, layout: str, folder: Path, seed: int) -> dict:
    from rclpy.action import ActionClient
    from mo2mo_msgs.action import WriteCharacter
    from mo2mo_ros.testing import GraphWatch
    from mo2mo_ros.tools.processes import NodeProcess
    from test_graph_processes import SEPARATE

    watch = GraphWatch(ros_node)
    specs = [('motion_copy_system', [])] if layout == 'composed' else SEPARATE
    t0 = time.monotonic()
    processes = [NodeProcess(exe, args, folder / f'{layout}_{seed}_{i}_{exe}.log')
                 for i, (exe, args) in enumerate(specs)]

    def alive():
        for p in processes:
            if not p.alive():
                raise RuntimeError(f'{p.name} exited {p.process.returncode}:\n{p.log_tail()}')
    row = {'ok': False, 'error': '', 'write_s': float('nan')}
    client = ActionClient(ros_node, WriteCharacter, '/operator/write')
    try:
        if not client.wait_for_server(timeout_sec=60):
            raise TimeoutError('no /operator/write server after 60 s')
        goal = WriteCharacter.Goal(character='ju', skill='expert', seed=seed)
        handle = watch.send_goal(client, goal, 60, alive=alive)
        if not handle.accepted:
            raise RuntimeError('goal refused')
        result = watch.wait(handle.get_result_async(), 300, 'write result', alive=alive).result
        row['write_s'] = time.monotonic() - t0
        row['ok'] = bool(result.success)
        row['error'] = '' if result.success else result.message
    except Exception as error:   # a failed run is counted and reported, the bench goes on
        row['error'] = f'{type(error).__name__}: {error}'
    finally:
        codes = [p.stop(timeout=20) for p in processes]
        client.destroy()
    row['codes'] = codes
    row['ok'] = row['ok'] and codes == [0] * len(codes)
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=30)
    parser.add_argument('--busy', type=int, default=2, help='busy processes beside the loop')
    parser.add_argument('--layouts', nargs='+', default=['composed', 'separate'],
                        choices=['composed', 'separate'])
    options = parser.parse_args()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from mo2mo_ros.testing import isolated_ros_environment
    import threading

    domain = isolated_ros_environment()
    folder = Path(tempfile.mkdtemp(prefix='bench_startup_'))
    os.environ.setdefault('ROS_LOG_DIR', str(folder / 'ros'))
    hogs = [multiprocessing.Process(target=busy, daemon=True) for _ in range(options.busy)]
    for hog in hogs:
        hog.start()
    print(f'ROS_DOMAIN_ID {domain}; {options.busy} busy processes; logs in {folder}', flush=True)
    rclpy.init()
    results = {}
    try:
        for layout in options.layouts:
            rows = []
            for k in range(options.runs):
                node = Node(f'startup_probe_{layout}_{k}')
                executor = SingleThreadedExecutor()
                executor.add_node(node)
                spinner = threading.Thread(target=executor.spin, daemon=True)
                spinner.start()
                try:
                    row = one_run(node, layout, folder, seed=k)
                finally:
                    executor.shutdown(timeout_sec=2)
                    node.destroy_node()
                rows.append(row)
                print(f'{layout} {k + 1}/{options.runs}: {"ok" if row["ok"] else "FAILED"} '
                      f'write done {row["write_s"]:.1f} s after start, exits {row["codes"]} '
                      f'{row["error"]}', flush=True)
            results[layout] = rows
    finally:
        for hog in hogs:
            hog.terminate()
        rclpy.try_shutdown()
    print()
    print('| layout | runs | completed a write | start -> write result, median / max [s] |')
    print('|---|---|---|---|')
    failed = 0
    for layout, rows in results.items():
        ok = [r for r in rows if r['ok']]
        failed += len(rows) - len(ok)
        times = [r['write_s'] for r in ok]
        span = f'{statistics.median(times):.1f} / {max(times):.1f}' if times else '-'
        print(f'| {layout} | {len(rows)} | {len(ok)} | {span} |')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
