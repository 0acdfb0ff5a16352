"""The e-stop latches and, in the composed real-time loop, is bounded (issue 29, items 2 and 7).

Item 2: an e-stop latches until an explicit resume. While latched ~/set_mode is refused, every
replay goal and every ~/write goal is aborted, each with the reason and how to resume; `mo2mo
write` exits 1 saying so (it used to resume the robot silently); a writing under way stops;
`mo2mo mode bilateral` resumes and a write then works.
Item 7: the composed real-time loop (robot_loop, sync_mode realtime) beside two busy processes:
every e-stop's zero force is written to both robots within 100 ms of the call (the loop's own
record, its period confirmed on the commands received), and the service answers within 100 ms.
"""
from pathlib import Path
import subprocess
import sys

import numpy as np
from rclpy.action import ActionClient
from std_srvs.srv import Trigger
import yaml

from mo2mo_msgs.action import Replay, WriteCharacter
from mo2mo_msgs.srv import SetMode
from mo2mo_ros.control.law import BilateralController, ControllerConfig
from mo2mo_ros.control.loop import BILATERAL, IDLE, ControlLoop
from mo2mo_ros.core.paths import config_dir
from mo2mo_ros.nodes.motion_copy_system import compose
from mo2mo_ros.nodes.robot_loop import compose_loop
from mo2mo_ros.testing import GraphWatch, NodeHarness, wait_until
from mo2mo_ros.testing.estop_probe import BusyProcesses, EStopProbe, percentile
from mo2mo_ros.tools.processes import NodeProcess

MO2MO = Path(sys.executable).parent / 'mo2mo'
HOME = [0.145, 0.055, 0.02]
#: a hang guard for what does not wait on the loop [s]
HANG_S = 300
#: the issue's bounds [s]: call -> zero force on both robots, call -> answer
ZERO_FORCE_WITHIN = ANSWER_WITHIN = 0.1


def mo2mo(*args, timeout=HANG_S) -> subprocess.CompletedProcess:
    return subprocess.run([str(MO2MO), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


# --- item 2: the latch ----------------------------------------------------------------------
def test_the_loop_latches_an_estop_until_resume_then_zero_force_until_a_mode():
    loop = ControlLoop(BilateralController(ControllerConfig()))
    loop.set_mode(BILATERAL)
    x = np.array(HOME)
    loop.update(0, {'leader': x, 'follower': x}, now=0.0)
    latch = loop.estop(now=1.0, wall=0.0)
    assert loop.estopped and loop.mode == IDLE
    for mode in (BILATERAL, IDLE):
        ok, why = loop.request_mode(mode)
        assert not ok and why == latch.reason(), why
        assert why.startswith('e-stop latched since t = 0.000 s') and 'mo2mo mode bilateral' in why
    assert loop.stopped_reason() == latch.reason()
    assert loop.estop(now=5.0) is latch                  # a second e-stop keeps the first's time
    ok, message = loop.resume(now=3.0)
    assert ok and message.startswith('e-stop released after 2.0 s'), message
    assert loop.latch is None and loop.estopped          # still zero force until a mode
    assert 'zero force until a mode is set' in loop.stopped_reason()
    assert loop.resume() == (True, 'no e-stop latched')
    assert loop.request_mode(BILATERAL) == (True, 'mode bilateral')
    assert not loop.estopped and loop.stopped_reason() == ''


def send_goal(client, goal, timeout: float = 30.0):
    """(status, result) of one action goal; the goal must be accepted."""
    assert client.wait_for_server(timeout_sec=30)
    future = client.send_goal_async(goal)
    wait_until(future.done, timeout, what='goal response')
    handle = future.result()
    assert handle.accepted, goal
    result = handle.get_result_async()
    wait_until(result.done, HANG_S, what='the result')
    return result.result().status, result.result().result


def test_an_estop_latches_the_graph_until_mo2mo_mode_resumes(ros, tmp_path):
    nodes = ros.add_nodes(compose(ros.context, overrides={'leader': {'home': HOME},
                                                          'follower': {'home': HOME}}))
    controller, operator = nodes[2], nodes[3]
    probe = ros.node('estop_latch_probe')
    GraphWatch(probe).wait_ready(120)
    set_mode = probe.create_client(SetMode, '/bilateral_controller/set_mode')
    replay = ActionClient(probe, Replay, '/bilateral_controller/replay')
    write = ActionClient(probe, WriteCharacter, '/operator/write')

    estop = mo2mo('estop')
    assert estop.returncode == 0, estop.stderr
    assert 'e-stop engaged and latched' in estop.stdout, estop.stdout
    assert 'mo2mo mode bilateral' in estop.stdout, estop.stdout
    assert controller.loop.latch is not None and controller.mode == 'idle'

    # ~/set_mode, a replay goal, a write goal: each refused with the reason and the way out
    answer = ros.call(set_mode, SetMode.Request(mode='bilateral'))
    assert not answer.success and answer.mode == 'idle'
    assert answer.message.startswith('e-stop latched since'), answer.message
    assert 'mo2mo mode bilateral' in answer.message, answer.message
    _, result = send_goal(replay, Replay.Goal(trajectory_bag=str(tmp_path / 'any_bag')))
    assert not result.success and 'e-stop latched since' in result.message, result.message
    assert 'nothing moved' in result.message
    wait_until(lambda: operator.estop_latched, 30, what="the operator to hear the controller's latch")
    _, result = send_goal(write, WriteCharacter.Goal(character='ju', skill='expert', seed=1))
    assert not result.success and 'e-stop latched since' in result.message, result.message
    assert operator.plan is None and operator.writing is None

    # `mo2mo write` no longer resumes the robot: it says why and exits 1
    refused = mo2mo('write', '十', '--skill', 'expert', '--seed', '3')
    assert refused.returncode == 1, refused.stdout + refused.stderr
    assert 'e-stop latched since' in refused.stderr, refused.stderr
    assert 'mo2mo mode bilateral' in refused.stderr and 'Traceback' not in refused.stderr
    assert controller.loop.latch is not None and controller.estopped
    assert controller.mode == 'idle'
    shown = mo2mo('mode')
    assert shown.stdout.strip() == 'idle' and 'e-stop latched since' in shown.stderr, shown

    # the explicit resume; a write then works; an e-stop during it stops it
    resumed = mo2mo('mode', 'bilateral')
    assert resumed.returncode == 0, resumed.stderr
    assert 'e-stop released after' in resumed.stdout and 'mode bilateral' in resumed.stdout
    assert controller.loop.latch is None and controller.mode == 'bilateral'
    wait_until(lambda: not operator.estop_latched, 30, what='the operator to hear the resume')
    assert write.wait_for_server(timeout_sec=30)
    future = write.send_goal_async(WriteCharacter.Goal(character='ju', skill='expert', seed=1))
    wait_until(future.done, 30, what='goal response')
    assert future.result().accepted
    result = future.result().get_result_async()
    wait_until(lambda: operator.plan is not None and operator.plan_time > 0.5, HANG_S,
               what='half a second of writing')
    assert ros.call(probe.create_client(Trigger, '/bilateral_controller/estop'),
                    Trigger.Request()).success
    wait_until(result.done, HANG_S, what='the write result after the e-stop')
    stopped = result.result().result
    assert not stopped.success and 'writing stopped after' in stopped.message, stopped.message
    assert 'e-stop latched since' in stopped.message
    assert operator.plan is None and operator.writing is None

    resume = probe.create_client(Trigger, '/bilateral_controller/resume')
    assert ros.call(resume, Trigger.Request()).success
    assert ros.call(set_mode, SetMode.Request(mode='bilateral')).success
    wait_until(lambda: not operator.estop_latched, 30, what='the operator to hear the resume')
    _, result = send_goal(write, WriteCharacter.Goal(character='ju', skill='expert', seed=1))
    assert result.success, result.message


def test_an_estop_in_the_composed_loop_stops_the_writing_in_its_period(ros, request):
    """The composed loop (robot_loop, lockstep) applies the e-stop itself: by the time ~/estop
    answers, both robots were written zero force and the hand has stopped writing (it does not
    wait for ~/status to reach the operator); the latch refuses the next write goal."""
    nodes = ros.add_nodes(compose_loop(ros.context, overrides={
        'leader': {'home': HOME}, 'follower': {'home': HOME}, 'robot_loop': {}}))
    controller, operator, loop = nodes[2], nodes[3], nodes[-1].loop
    probe = ros.node('estop_composed_probe')
    loop.start()
    request.addfinalizer(loop.stop)   # before the harness destroys the nodes
    GraphWatch(probe).wait_ready(120)
    write = ActionClient(probe, WriteCharacter, '/operator/write')
    assert write.wait_for_server(timeout_sec=30)
    future = write.send_goal_async(WriteCharacter.Goal(character='ju', skill='expert', seed=1))
    wait_until(future.done, 30, what='goal response')
    result = future.result().get_result_async()
    wait_until(lambda: operator.plan is not None and operator.plan_time > 0.3, HANG_S,
               what='0.3 s of writing')
    answer = ros.call(probe.create_client(Trigger, '/bilateral_controller/estop'),
                      Trigger.Request())
    assert answer.success and 'zero force written to leader and follower' in answer.message
    assert operator.plan is None and operator.estop_latched.startswith('e-stop latched')
    record = loop.estops[-1]
    assert 0 < record.latency < 1.0 and set(record.robots) == {'leader', 'follower'}
    assert not any(controller._command_msgs[r].msg.force.any() for r in ('leader', 'follower'))
    wait_until(result.done, HANG_S, what='the write result')
    stopped = result.result().result
    assert not stopped.success and 'writing stopped after' in stopped.message, stopped.message
    _, refused = send_goal(write, WriteCharacter.Goal(character='ju', skill='expert', seed=2))
    assert not refused.success and 'e-stop latched since' in refused.message, refused.message


# --- item 7: bounded in the composed real-time loop -----------------------------------------
def composed_realtime_config(folder: Path) -> Path:
    """The shipped config/ with robot_loop's sync_mode realtime (`mo2mo up --composed` in real
    time) and every 10th period's samples published: this probe, starved by the busy processes,
    cannot take 2,000 commands/s (the e-stop's own commands are published whatever it is)."""
    import shutil
    config = folder / 'config'
    shutil.copytree(config_dir(), config)
    path = config / 'robot_loop.yaml'
    values = yaml.safe_load(path.read_text())
    (section,) = values.values()
    section['ros__parameters'].update(sync_mode='realtime', publish_divisor=10)
    path.write_text(yaml.safe_dump(values))
    return config


def test_composed_realtime_estops_are_bounded_beside_two_busy_processes(ros, tmp_path):
    loop = NodeProcess('robot_loop', [], tmp_path / 'robot_loop.log',
                       args=['--config-dir', str(composed_realtime_config(tmp_path))])
    trials = []
    try:
        with NodeHarness() as streams:    # the command streams on their own executor (and DDS
            node = ros.node('estop_bound_probe')   # participant): they never delay an answer
            probe = EStopProbe(node, streams.node('estop_bound_streams'))

            def alive():
                if not loop.alive():
                    raise RuntimeError(f'robot_loop exited {loop.process.returncode}:\n'
                                       f'{loop.log_tail()}')
            GraphWatch(node).wait_ready(120, alive=alive)
            probe.wait_ready(30)
            with BusyProcesses(2):
                for _ in range(10):
                    trials.append(probe.estop_trial(drive=0.5, timeout=60))
                    alive()
    finally:
        code = loop.stop(timeout=30)
    report = '\n'.join(t.describe() for t in trials)
    print(report)
    for trial in trials:
        assert not trial.problems, report
        assert trial.to_zero_force is not None, report
        # the loop's record is of a write after the call, within the bound
        assert 0 < trial.to_zero_force <= ZERO_FORCE_WITHIN, report
        # the answer here (and the controller's share of it: handed back after the write)
        assert trial.to_zero_force <= trial.to_answer_sent <= trial.to_answer, report
        assert trial.to_answer <= ANSWER_WITHIN, report
    zero = [t.to_zero_force * 1e3 for t in trials]
    answer = [t.to_answer * 1e3 for t in trials]
    print(f'call -> zero force p50 {percentile(zero, 50):.1f} ms, max {max(zero):.1f} ms; '
          f'call -> answer p50 {percentile(answer, 50):.1f} ms, max {max(answer):.1f} ms')
    assert code == 0, loop.log_tail()
