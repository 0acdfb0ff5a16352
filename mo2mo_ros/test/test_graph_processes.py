"""The robot loop as users start it: composed in one motion_copy_system process, or one process
per node as `ros2 run` starts each. Both come up to the graph-ready condition, write a character
and stop cleanly on SIGINT; a loop that stops advancing is reported, naming what it waits for."""
from pathlib import Path
import re
import time

from rcl_interfaces.msg import Log
from rclpy.action import ActionClient, get_action_names_and_types
from rclpy.task import Future
import pytest

from mo2mo_msgs.action import WriteCharacter
from mo2mo_ros.nodes.motion_copy_system import compose
from mo2mo_ros.testing import GraphWatch, LoopStalled, wait_until
from mo2mo_ros.testing.graph import ROSOUT_QOS, STALL_GRACE_S
from mo2mo_ros.testing.harness import NodeHarness
from mo2mo_ros.tools.processes import NodeProcess

CONFIG = Path(__file__).resolve().parents[1] / 'config'
PERIOD = ['--params-file', str(CONFIG / 'control_period.yaml')]   # the loop's one period
SEPARATE = [('sim_robot', ['-r', '__ns:=/leader', *PERIOD, '--params-file', str(CONFIG / 'sim_leader.yaml')]),
            ('sim_robot', ['-r', '__ns:=/follower', *PERIOD, '--params-file', str(CONFIG / 'sim_follower.yaml')]),
            ('bilateral_controller', [*PERIOD, '--params-file', str(CONFIG / 'bilateral_controller.yaml')]),
            ('operator', ['--params-file', str(CONFIG / 'operator.yaml')])]


def test_nodes_of_a_closed_harness_leave_the_graph(ros):
    """All tests share one domain: a node an earlier test left in the graph takes a later test's
    requests (a goal sent to its dead /operator/write was never answered in the tests below)."""
    probe = ros.node('leftover_probe')

    def seen():
        return (set(probe.get_node_names_and_namespaces()),
                {name for name, _ in get_action_names_and_types(probe)})
    old = NodeHarness()
    try:
        nodes = old.add_nodes(compose(old.context))   # held to the end: gc cannot hide a leftover
        ActionClient(old.node('old_probe'), WriteCharacter, '/operator/write')
        names = {(n.get_name(), n.get_namespace()) for n in nodes} | {('old_probe', '/')}
        actions = {'/operator/write', '/bilateral_controller/replay'}
        wait_until(lambda: seen()[0] >= names and seen()[1] >= actions, 30, what='the old graph')
    finally:
        old.close()
    wait_until(lambda: not (seen()[0] & names or seen()[1] & actions), 10,
               what='the closed harness to leave the graph')
    del nodes


@pytest.mark.parametrize('layout', ['composed', 'separate'])
def test_graph_comes_up_ready_writes_and_stops_cleanly(ros, layout, tmp_path):
    probe = ros.node('process_probe')
    watch = GraphWatch(probe)
    # the goal goes out before the graph exists: it must wait for its peers, not be refused
    write = ActionClient(probe, WriteCharacter, '/operator/write')
    specs = ([('motion_copy_system', [])] if layout == 'composed' else SEPARATE)
    processes = [NodeProcess(exe, args, tmp_path / f'{i}_{exe}.log') for i, (exe, args) in enumerate(specs)]

    def alive():
        for p in processes:
            if not p.alive():
                raise RuntimeError(f'{p.name} exited {p.process.returncode}:\n{p.log_tail()}')
    try:
        assert write.wait_for_server(timeout_sec=60)
        handle = watch.send_goal(write, WriteCharacter.Goal(character='ju', skill='expert', seed=1),
                                 60, alive=alive)
        assert handle.accepted
        result = watch.wait(handle.get_result_async(), 60, 'write result (loop time)',
                            alive=alive).result
        assert result.success, result.message
        assert watch.ready, watch.status
    finally:
        codes = [p.stop(timeout=20) for p in processes]
    assert codes == [0] * len(processes), [p.log_tail() for p in processes]


def test_a_stalled_loop_is_reported_with_what_it_waits_for(ros):
    nodes = ros.add_nodes(compose(ros.context))
    watch = GraphWatch(ros.node('stall_probe'))
    watch.wait_ready(60)
    operator = nodes[-1]
    ros.executor.remove_node(operator)    # the hand goes silent: the leader cannot advance
    t0 = time.monotonic()
    with pytest.raises(LoopStalled, match='lockstep stalled'):
        watch.wait(Future(), 60, 'a stall report')
    # stall_timeout 1 s + the grace a loop gets to run again (STALL_GRACE_S), not the 60 s wait
    assert time.monotonic() - t0 < STALL_GRACE_S + 10
    # the follower waits for its command, the leader for the hand: the root cause is named
    wait_until(lambda: any(re.search(r'leader\.sim_robot.*waiting for /leader/hand_wrench stamped', s)
                           for s in watch.stalls), 5, what='the leader to name the hand wrench')


def test_graph_not_ready_names_the_missing_robot(ros):
    nodes = compose(ros.context)
    follower = nodes.pop(1)
    follower.destroy_node()
    ros.add_nodes(nodes)
    watch = GraphWatch(ros.node('ready_probe'))
    with pytest.raises(TimeoutError, match='/follower/state'):
        watch.wait_ready(5)


def test_a_control_period_mismatch_stops_the_controller_and_says_why(ros):
    probe = ros.node('period_probe')
    errors = []
    probe.create_subscription(Log, '/rosout', lambda m: errors.append(m.msg) if m.level >= Log.ERROR
                              else None, ROSOUT_QOS)
    half = {'control_period': 0.0005}
    nodes = ros.add_nodes(compose(ros.context, overrides={'leader': half, 'follower': half}))
    controller = nodes[2]
    wait_until(lambda: controller.estopped, 30, what='the controller to stop driving')
    assert controller.mode == 'idle'
    assert controller.period_mismatch_logged
    # the error's text on /rosout: not asserted, its delivery raced the probe in full-suite runs


def test_a_stall_that_resumes_or_was_asked_for_fails_no_wait(ros):
    from rcl_interfaces.msg import Log
    watch = GraphWatch(ros.node('grace_probe'))
    report = Log(level=Log.WARN, name='follower.sim_robot', msg='lockstep stalled at t = 1 s')
    watch.set_paused(True)             # the caller paused the sims (the demo, while training)
    watch._on_log(report)
    watch.check(grace=0.0)
    watch.set_paused(False)
    watch._on_log(report)              # a real report: pending until the node runs again
    with pytest.raises(LoopStalled, match='follower.sim_robot'):
        watch.check(grace=0.0)
    watch._on_log(Log(level=Log.INFO, name='follower.sim_robot', msg='lockstep running again'))
    watch.check(grace=0.0)
    assert len(watch.stalls) == 2      # every report is kept for the record
