"""The robot seam and the controller's loop logic without ROS: robots/robot.py MujocoRobot (its input
checks, sensors and clock) and control/loop.py ControlLoop (lockstep matching, re-announced
and late states, period check, hold, watchdog, e-stop, mode requests), driven by plain calls as
the composed loop drives them; and the two together closing the bilateral loop."""
import numpy as np
import pytest

from mo2mo_ros.control.law import BilateralController, ControllerConfig
from mo2mo_ros.control.loop import BILATERAL, IDLE, ControlLoop, Outputs
from mo2mo_ros.robots.robot import CLAMPED, NOT_FINITE, MujocoRobot
from mo2mo_ros.robots.robot_model import HOME

PERIOD = 1e-3
PERIOD_NS = 1_000_000


class Recorded(Outputs):
    def __init__(self):
        self.commands, self.cached, self.zeros, self.events = [], {}, [], []

    def command(self, role, stamp_ns, force, observer):
        self.commands.append((role, stamp_ns, np.array(force), observer is not None))
        self.cached[role] = (stamp_ns, np.array(force))

    def cache_command(self, role, stamp_ns, force):
        self.cached[role] = (stamp_ns, np.array(force))

    def zero_force(self, role):
        self.zeros.append(role)

    def event(self, kind, message):
        self.events.append((kind, message))


def make_loop(mode=BILATERAL, sync_mode='lockstep', **settings):
    out = Recorded()
    loop = ControlLoop(BilateralController(ControllerConfig(period=PERIOD)), sync_mode=sync_mode,
                       outputs=out, **settings)
    loop.set_mode(mode)
    return loop, out


# --- the seam ---------------------------------------------------------------------------------
def test_mujoco_robot_advances_one_period_per_write_and_makes_bad_input_safe():
    robot = MujocoRobot('follower', PERIOD, home=HOME)
    first = robot.read()
    assert first.stamp_ns == 0 and np.allclose(first.position, HOME, atol=2e-6)
    again = robot.read()                                 # no advance: the same sample, no new draw
    assert np.array_equal(first.position, again.position)
    assert np.array_equal(first.external_force, again.external_force)
    gravity = [0.0, 0.0, 0.3 * 9.81]
    assert robot.write(gravity) == ''
    assert robot.read().stamp_ns == PERIOD_NS
    assert robot.write([np.nan, 0.0, 0.0]) == NOT_FINITE and robot.rejected_inputs == 1
    assert robot.write([1e9, 0.0, 0.0]) == CLAMPED and robot.clamped_inputs == 1
    assert robot.read().stamp_ns == 3 * PERIOD_NS        # a bad input still is the period's
    assert abs(robot.read().position[0] - HOME[0]) < 0.01   # 1e9 N was clamped, not applied


def test_a_hand_force_beyond_the_sensor_range_is_zero_force_on_the_leader():
    robot = MujocoRobot('leader', PERIOD, home=HOME, sensors=None, max_hand_force=50.0)
    assert robot.set_hand([1e9, 0.0, 0.0]) == 'beyond range' and robot.out_of_range_inputs == 1
    for _ in range(100):
        robot.write([0.0, 0.0, 0.3 * 9.81])
    assert abs(robot.read().position[0] - HOME[0]) < 1e-6   # the hand pushed nothing
    robot.set_hand([2.0, 0.0, 0.0])
    for _ in range(100):
        robot.write([0.0, 0.0, 0.3 * 9.81])
    assert robot.read().position[0] > HOME[0] + 1e-3        # a real reading does push


def test_a_period_that_is_not_whole_physics_steps_is_refused():
    with pytest.raises(ValueError, match='control_period = 0.00015'):
        MujocoRobot('follower', 1.5e-4)


# --- the loop logic ---------------------------------------------------------------------------
def test_lockstep_answers_a_period_once_both_robots_are_in_and_repeats_its_answer():
    loop, out = make_loop()
    x = np.array(HOME)
    assert loop.receive('leader', 0, x, now=0.0) == 'new'
    assert out.commands == []                            # waits for the follower's period 0
    assert loop.waiting_for() == 'the first follower/state'
    loop.receive('follower', 0, x, now=0.0)
    assert [(r, t) for r, t, _, _ in out.commands] == [('leader', 0), ('follower', 0)]
    assert loop.receive('follower', 0, x, now=0.001) == 'repeat'   # re-announced
    loop.update(PERIOD_NS, {'leader': x, 'follower': x}, now=0.002)
    assert [(r, t) for r, t, _, _ in out.commands[2:]] == [('leader', PERIOD_NS),
                                                           ('follower', PERIOD_NS)]
    assert loop.receive('leader', 0, x, now=0.003) == 'old'
    assert loop.periods_answered == 2


def test_robots_at_different_periods_are_answered_alone_until_they_meet():
    loop, out = make_loop()
    x = np.array(HOME)
    loop.receive('leader', 5 * PERIOD_NS, x, 0.0)
    loop.receive('follower', 3 * PERIOD_NS, x, 0.0)
    assert [(r, t) for r, t, _, _ in out.commands] == [('follower', 3 * PERIOD_NS)]
    assert loop.periods_answered == 0


def test_stamps_that_do_not_advance_by_the_period_stop_the_controller():
    loop, out = make_loop()
    x = np.array(HOME)
    loop.update(0, {'leader': x, 'follower': x}, 0.0)
    loop.update(2 * PERIOD_NS, {'leader': x, 'follower': x}, 0.001)
    assert loop.period_mismatch_logged and loop.estopped and loop.mode == IDLE
    assert np.all(out.commands[-1][2] == 0.0)
    assert out.events[-1][0] == 'period_mismatch' and 'advance by 2 ms' in out.events[-1][1]


def test_hold_sends_zero_force_when_a_robot_falls_silent_and_resumes_when_heard():
    loop, out = make_loop(hold_timeout=0.05)
    x = np.array(HOME)
    for k in range(3):
        loop.update(k * PERIOD_NS, {'leader': x, 'follower': x}, now=k * 0.001)
    loop.receive('leader', 3 * PERIOD_NS, x, now=0.06)
    loop.tick(0.06)                                     # follower silent for 58 ms
    assert loop.holding == ('follower',) and sorted(out.zeros) == ['follower', 'leader']
    assert out.events[-1][0] == 'hold'
    loop.tick(0.07)
    assert len(out.zeros) == 2                          # once per hold
    loop.receive('follower', 3 * PERIOD_NS, x, now=0.071)
    loop.tick(0.072)
    assert loop.holding == () and out.events[-1][0] == 'heard_again'


def test_watchdog_goes_idle_with_zero_force_and_estop_answers_the_waiting_robot():
    loop, out = make_loop(watchdog_periods=100)
    x = np.array(HOME)
    loop.update(0, {'leader': x, 'follower': x}, now=0.0)
    loop.tick(0.05)
    assert loop.mode == BILATERAL
    loop.tick(0.2)                                      # 200 ms > 100 periods
    assert loop.mode == IDLE and [k for k, _ in out.events][-2:] == ['watchdog', 'mode']
    assert sorted(out.zeros) == ['follower', 'leader']
    assert loop.request_mode(BILATERAL) == (True, 'mode bilateral')
    loop.receive('leader', PERIOD_NS, x, now=0.3)       # waits for the follower's period 1
    loop.estop()
    assert out.commands[-1][:2] == ('leader', PERIOD_NS) and np.all(out.commands[-1][2] == 0)
    assert np.all(out.cached['follower'][1] == 0)       # a re-announcement gets zero force too
    assert loop.estopped and loop.mode == IDLE
    ok, why = loop.request_mode(BILATERAL)              # latched (test/red_team/test_estop.py)
    assert not ok and why.startswith('e-stop latched')
    assert loop.resume()[0]
    ok, why = loop.request_mode('motion_copy')
    assert not ok and 'replay' in why


# --- seam and logic together: the composed loop's period ----------------------------------------
def test_two_mujoco_robots_and_the_loop_close_the_bilateral_loop_by_direct_calls():
    """read -> update -> write in one thread, no ROS: the hand pushes the leader 2 N along x;
    the follower follows it in free air (a 3 cm move) within a millimetre."""
    robots = {r: MujocoRobot(r, PERIOD, home=HOME) for r in ('leader', 'follower')}
    robots['follower'].sim.reset([HOME[0], HOME[1], 0.03])   # above the paper
    robots['leader'].sim.reset([HOME[0], HOME[1], 0.03])
    answers = {}

    class Direct(Outputs):
        def command(self, role, stamp_ns, force, observer):
            answers[role] = force

    loop = ControlLoop(BilateralController(ControllerConfig(period=PERIOD)), outputs=Direct(),
                       sync_duration=0.0)
    loop.set_mode(BILATERAL)
    robots['leader'].set_hand([2.0, 0.0, 0.0])
    for k in range(600):
        readings = {r: robot.read() for r, robot in robots.items()}
        loop.update(readings['leader'].stamp_ns, {r: s.position for r, s in readings.items()},
                    now=k * PERIOD)
        for role, robot in robots.items():
            robot.write(answers[role])
    leader, follower = robots['leader'].position, robots['follower'].position
    assert leader[0] - HOME[0] > 0.01                     # the hand moved the leader
    assert abs(leader[0] - follower[0]) < 1e-3            # and the follower copied it
    assert loop.periods_answered == 600 and not loop.estopped


def test_the_period_has_one_home():
    """control_period is set in config/control_period.yaml only, for every node of the loop, and
    its value is the code's default (sims and controller)."""
    from pathlib import Path
    import yaml
    from mo2mo_ros.core.motion import CONTROL_PERIOD
    config = Path(__file__).resolve().parents[1] / 'config'
    (section,) = yaml.safe_load((config / 'control_period.yaml').read_text()).values()
    assert section['ros__parameters'] == {'control_period': CONTROL_PERIOD}
    assert ControllerConfig().period == CONTROL_PERIOD
    for path in config.glob('*.yaml'):
        if path.name != 'control_period.yaml':
            for node in (yaml.safe_load(path.read_text()) or {}).values():
                params = node.get('ros__parameters', {}) if isinstance(node, dict) else {}
                assert not {'period', 'control_period'} & set(params), path.name
