"""Recorder throughput: sustained messages/s with zero drops, beside a bare `mcap` writer.

    source scripts/setup.sh && python bench/bench_recorder.py [--seconds 3] [--topics 3]

1. Writer alone, offline, the same serialized RobotState bytes (CPU bound):
   a bare mcap.Writer, bags' BagWriter (rosbag2 layout, metadata) and BagRecording
   (BagWriter on its thread behind the queue, what the node uses). Ratio bare / ours.
2. End to end over DDS: a publisher process sends --topics topics at increasing rates; the
   recorder node (in this process, spun by a SingleThreadedExecutor as `main` does) records;
   drops = published - written. Reports each level, the highest rate with zero drops, and that
   rate against the bare writer's. On 2 shared cores the Python publisher is the first limit.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path


def serialized_states(n: int) -> list[bytes]:
    from rclpy.serialization import serialize_message
    from mo2mo_msgs.msg import RobotState
    out = []
    for i in range(n):
        msg = RobotState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = i // 1000, (i % 1000) * 1_000_000
        msg.position = [0.001 * i, 0.0, 0.1]
        msg.external_force = [1.0, -1.0, float(i)]
        out.append(bytes(serialize_message(msg)))
    return out


def bench_writers(messages: list[bytes], topics: int, folder: Path) -> dict[str, float]:
    from mcap.writer import CompressionType, Writer
    from mo2mo_ros.bags import (DEFAULT_CHUNK_SIZE, ROBOT_STATE_TYPE, BagRecording, BagWriter,
                                message_definition, qos_profile)
    names = [f'/bench/t{k}' for k in range(topics)]
    rates = {}

    t0 = time.perf_counter()
    with open(folder / 'bare.mcap', 'wb') as stream:
        writer = Writer(stream, chunk_size=DEFAULT_CHUNK_SIZE,
                        compression=CompressionType.NONE)
        writer.start(profile='ros2')
        schema = writer.register_schema(ROBOT_STATE_TYPE, 'ros2msg',
                                        message_definition(ROBOT_STATE_TYPE).encode())
        channels = [writer.register_channel(name, 'cdr', schema) for name in names]
        for i, data in enumerate(messages):
            writer.add_message(channels[i % topics], i * 1000, data, i * 1000, i)
        writer.finish()
    rates['bare mcap.Writer'] = len(messages) / (time.perf_counter() - t0)

    t0 = time.perf_counter()
    with BagWriter(folder / 'bagwriter') as bag:
        for name in names:
            bag.add_topic(name, ROBOT_STATE_TYPE, [qos_profile()])
        for i, data in enumerate(messages):
            bag.write(names[i % topics], data, i * 1000, i * 1000, i)
    rates['BagWriter'] = len(messages) / (time.perf_counter() - t0)

    t0 = time.perf_counter()
    recording = BagRecording(folder / 'recording')
    for name in names:
        recording.add_topic(name, ROBOT_STATE_TYPE, [qos_profile()])
    for i, data in enumerate(messages):
        recording.put(names[i % topics], data, i * 1000, i * 1000, i)
    summary = recording.close()
    rates['BagRecording (queue + thread)'] = len(messages) / (time.perf_counter() - t0)
    assert summary.messages_written == len(messages), summary.describe()
    return rates


def publisher_main(topics: int, rate: float, seconds: float) -> None:
    """Child process: publish RobotState on /bench/t<k> at rate Hz each, then print the count."""
    import rclpy
    from rclpy.node import Node
    from mo2mo_msgs.msg import RobotState
    rclpy.init()
    node = Node('bench_publisher')
    pubs = [node.create_publisher(RobotState, f'/bench/t{k}', 10000) for k in range(topics)]
    deadline = time.monotonic() + 20.0
    while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.3)
    msg = RobotState()
    sent, t0 = 0, time.perf_counter()
    batch = max(1, int(rate / 1000))   # send in 1 ms bursts: Python cannot sleep 50 us
    period = batch / rate
    k = 0
    while True:
        now = time.perf_counter()
        if now - t0 >= seconds:
            break
        target = t0 + k * period
        if now < target:
            time.sleep(min(target - now, 0.0005))
            continue
        for _ in range(batch):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sent, 1_000_000_000)
            for p in pubs:
                p.publish(msg)
            sent += topics
        k += 1
    elapsed = time.perf_counter() - t0
    print(f'SENT {sent} {sent / elapsed:.0f}', flush=True)
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()


def run_level(node, folder: Path, topics: int, rate: float, seconds: float) -> dict:
    bag_name = f'level_{int(rate)}'
    child = subprocess.Popen([sys.executable, __file__, '--publisher', str(topics), str(rate),
                              str(seconds)], stdout=subprocess.PIPE, text=True)
    ok, message, _ = node.start_recording(bag_name)
    assert ok, message
    out, _ = child.communicate(timeout=seconds + 60)
    sent_line = [line for line in out.splitlines() if line.startswith('SENT')]
    sent, achieved = (int(float(x)) for x in sent_line[0].split()[1:3])
    # let the last messages arrive before stopping
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and sum(node._recording.received.values()) < sent:
        time.sleep(0.05)
    summary = node.stop_recording()
    return {'rate_per_topic': rate, 'published': sent, 'published_rate': achieved,
            'received': summary.messages_received, 'written': summary.messages_written,
            'dropped': sent - summary.messages_written}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=3.0, help='per level')
    parser.add_argument('--topics', type=int, default=3)
    parser.add_argument('--rates', type=float, nargs='+',
                        default=[1000, 2000, 4000, 6000, 8000, 10000, 12000],
                        help='per-topic rates [Hz] to try, in increasing order')
    parser.add_argument('--offline-messages', type=int, default=200_000)
    options = parser.parse_args()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from mo2mo_ros.nodes.recorder import RecorderNode
    from mo2mo_ros.testing import isolated_ros_environment

    isolated_ros_environment()
    folder = Path(tempfile.mkdtemp(prefix='bench_recorder_'))
    print(f'bags in {folder}; {os.cpu_count()} CPUs')

    print('\n1. writers alone, the same serialized RobotState bytes, '
          f'{options.offline_messages} messages, {options.topics} topics')
    rates = bench_writers(serialized_states(options.offline_messages), options.topics, folder)
    bare = rates['bare mcap.Writer']
    for name, rate in rates.items():
        print(f'   {name:40s} {rate:10.0f} msg/s   bare/this = {bare / rate:4.2f}')

    print(f'\n2. end to end over DDS, {options.topics} topics, {options.seconds:.0f} s per level')
    rclpy.init()
    node = RecorderNode(parameter_overrides=[
        Parameter('output_dir', value=str(folder / 'dds')),
        Parameter('topics', value=[f'/bench/t{k}' for k in range(options.topics)]),
        Parameter('graph_scan_period', value=0.1)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    best = None
    try:
        for rate in options.rates:
            level = run_level(node, folder / 'dds', options.topics, rate, options.seconds)
            print(f'   {options.topics} x {rate:6.0f} Hz: published {level["published"]:7d} '
                  f'({level["published_rate"]:6d} msg/s), written {level["written"]:7d}, '
                  f'dropped {level["dropped"]}')
            if level['dropped'] == 0:
                best = level
            else:
                break
    finally:
        node.close()
        executor.shutdown()
        spinner.join(timeout=5.0)
        node.destroy_node()
        rclpy.try_shutdown()
    if best:
        print(f'\n   highest sustained with zero drops: {best["published_rate"]} msg/s '
              f'({options.topics} x {best["rate_per_topic"]:.0f} Hz); '
              f'bare writer / this = {bare / best["published_rate"]:.2f}')
    else:
        print('\n   drops already at the lowest level')


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == '--publisher':
        publisher_main(int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]))
    else:
        main()
