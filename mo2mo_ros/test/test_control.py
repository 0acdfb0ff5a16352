"""The control law alone (ROS-free): gains, observers and closed-loop stability on MuJoCo robots,
command saturation and the replay envelope."""
import numpy as np
import pytest

from mo2mo_ros.control.law import BilateralController, ControllerConfig, GRAVITY
from mo2mo_ros.core.replay import TrajectoryLimits
from mo2mo_ros.robots.robot_model import BrushRobot, PaperContact

HOME = [0.05, 0.05, 0.01]


def hand_press(t, leader, press=2.0, move=True):
    """A simple impedance hand: hover, press down `press` N at t > 0.5 s, stroke +x 50 mm."""
    progress = np.clip((t - 1.5) / 1.5, 0, 1) if move else 0.0
    plan = np.array([0.05 + 0.05 * progress, 0.05, 0.0 if t > 0.5 else 0.01])
    plan_velocity = np.array([0.05 / 1.5 if move and 1.5 < t < 3.0 else 0.0, 0.0, 0.0])
    down = np.array([0.0, 0.0, -press if t > 0.5 else 0.0])
    return 300.0 * (plan - leader.position) + 15.0 * (plan_velocity - leader.velocity) + down


def run_bilateral(paper_stiffness=1000.0, duration=3.5, release_at=None, hand=True, **settings):
    config = ControllerConfig(**settings)
    leader, follower = BrushRobot(False), BrushRobot(True, PaperContact(stiffness=paper_stiffness))
    leader.reset(HOME)
    follower.reset(HOME)
    law = BilateralController(config)
    substeps = int(round(config.period / leader.timestep))
    tau_l = tau_f = np.array([0.0, 0.0, config.gravity_axis_mass * GRAVITY])
    log = []
    for k in range(int(duration / config.period)):
        t = k * config.period
        law.observe(leader.position, tau_l, follower.position, tau_f)
        tau_l, tau_f = law.bilateral()
        h = hand_press(t, leader) if hand and (release_at is None or t < release_at) else np.zeros(3)
        leader.step(tau_l, h, substeps)
        follower.step(tau_f, None, substeps)
        log.append(np.concatenate([[t], leader.position, follower.position,
                                   leader.external_force, follower.external_force,
                                   law.follower.external_force]))
    return np.array(log)


def test_table1_gains_make_the_differential_mode_critically_damped():
    config = ControllerConfig()
    assert (config.kp, config.kd, config.pseudo_derivative_pole, config.force_filter_pole) == \
        (1200.0, 70.0, 40.0, 20.0)
    zeta = config.kd / (2 * np.sqrt(config.kp))
    assert zeta == pytest.approx(1.01, abs=0.005)
    # Error dynamics e'' = -Kp e - Kd e' on an ideal double integrator: no overshoot.
    dt, e, de, lowest = 1e-5, 1.0, 0.0, 1.0
    for _ in range(int(0.5 / dt)):
        de += dt * (-config.kp * e - config.kd * de)
        e += dt * de
        lowest = min(lowest, e)
    assert lowest > -1e-3 and abs(e) < 1e-3


def test_dob_rejects_a_constant_disturbance():
    config = ControllerConfig()
    errors = {}
    for use_dob in (True, False):
        robot = BrushRobot(False)
        robot.reset(HOME)
        law = BilateralController(config)
        observer = law.follower
        tau = np.array([0.0, 0.0, config.gravity_axis_mass * GRAVITY])
        for k in range(2000):
            observer.update(robot.position, tau)
            hold = -config.kp * (observer.position - HOME) - config.kd * observer.velocity
            compensation = observer.disturbance if use_dob else np.array([0, 0, 0.3 * GRAVITY])
            tau = config.nominal_mass * hold + compensation
            disturbance = np.array([4.0, -3.0, 5.0]) if k > 500 else np.zeros(3)
            robot.step(tau, disturbance, 10)
        errors[use_dob] = np.abs(robot.position - HOME).max()
    assert errors[True] < 1e-4          # < 0.1 mm under a 5 N push
    assert errors[False] > 20 * errors[True]


def test_rfob_estimate_converges_to_the_true_contact_force():
    config = ControllerConfig()
    robot = BrushRobot(True, PaperContact(stiffness=2000.0))
    robot.reset([0.05, 0.05, 0.0])
    observer = BilateralController(config).follower
    tau = np.array([0.0, 0.0, 0.3 * GRAVITY - 3.0])   # press 3 N into the paper
    for _ in range(1500):
        observer.update(robot.position, tau)
        robot.step(tau, None, 10)
    true_force = robot.contact_force()
    assert true_force[2] == pytest.approx(3.0, rel=0.02)
    np.testing.assert_allclose(observer.external_force, true_force, atol=0.05)


@pytest.mark.parametrize('paper_stiffness', [300.0, 2000.0, 10000.0])
def test_bilateral_is_transparent_and_stable_across_paper_stiffness(paper_stiffness):
    log = run_bilateral(paper_stiffness)
    steady = log[log[:, 0] > 1.0]
    position_rms = np.sqrt(np.mean((steady[:, 1:4] - steady[:, 4:7]) ** 2, axis=0))
    force_rms = np.sqrt(np.mean((steady[:, 7:10] + steady[:, 10:13]) ** 2, axis=0))
    assert position_rms.max() < 2e-4                     # follower tracks within 0.2 mm rms
    assert force_rms[2] < 0.3                            # hand balances the paper's reaction
    assert force_rms[0] < 1.0                            # stroke drag felt, bounded
    assert 0.8 < steady[-1, 12] < 2.5                    # the follower really presses
    assert np.isfinite(log).all() and np.abs(log[:, 1:7]).max() < 0.25


def test_stable_in_free_air_with_no_hand():
    log = run_bilateral(hand=False, duration=2.0)
    np.testing.assert_allclose(log[-1, 1:4], HOME, atol=1e-4)
    np.testing.assert_allclose(log[-1, 4:7], HOME, atol=1e-4)


def test_stable_when_the_operator_lets_go_on_stiff_paper():
    log = run_bilateral(paper_stiffness=10000.0, release_at=2.0, duration=4.0)
    after = log[log[:, 0] > 3.0]
    speed = np.abs(np.diff(after[:, 1:7], axis=0)).max() / 1e-3
    assert speed < 0.05                                   # comes to rest, no oscillation
    assert np.abs(after[:, 1:4] - after[:, 4:7]).max() < 1e-3
    assert np.abs(after[:, 10:13]).max() < 0.5            # the brush lifts off the paper


def test_motion_copy_reproduces_saved_position_and_force():
    """Save the leader in bilateral mode, then replay it with the follower alone."""
    config = ControllerConfig()
    saved = run_bilateral(2000.0, duration=3.5)
    follower = BrushRobot(True, PaperContact(stiffness=2000.0))
    follower.reset(HOME)
    law = BilateralController(config)
    tau = np.array([0.0, 0.0, config.gravity_axis_mass * GRAVITY])
    leader_velocity = np.gradient(saved[:, 1:4], config.period, axis=0)
    log = []
    for k, row in enumerate(saved):
        law.follower.update(follower.position, tau)
        # the saved leader force: the hand's force on the leader
        tau = law.motion_copy(row[1:4], leader_velocity[k], row[7:10])
        follower.step(tau, None, 10)
        log.append(np.concatenate([follower.position, follower.external_force]))
    log = np.array(log)
    steady = slice(1000, None)
    assert np.sqrt(np.mean((log[steady, :3] - saved[steady, 4:7]) ** 2)) < 5e-4
    assert np.sqrt(np.mean((log[steady, 5] - saved[steady, 12]) ** 2)) < 0.3


def test_commands_saturate_at_the_force_and_workspace_limits():
    config = ControllerConfig(max_force=5.0)
    law = BilateralController(config)
    law.observe([0.30, 0.05, 0.02], np.zeros(3), [0.25, 0.05, 0.02], np.zeros(3))
    # 5 cm apart in x: the PD asks for far more than 5 N
    tau_l, tau_f = law.bilateral()
    assert np.abs(tau_l).max() <= 5.0 and np.abs(tau_f).max() <= 5.0
    assert law.last_saturation.force
    # both are outside the workspace (x > 0.21 m): the follower, pulled further out towards
    # the leader, gets no x force; the leader, pulled back in, keeps its (clipped) force
    assert law.last_saturation.workspace
    assert tau_f[0] == 0.0 and tau_l[0] == -5.0
    law = BilateralController(ControllerConfig())
    law.observe([0.05, 0.05, 0.02], np.zeros(3), [0.05, 0.05, 0.02], np.zeros(3))
    law.bilateral()
    assert not law.last_saturation.force and not law.last_saturation.workspace


def test_the_replay_envelope_clamps_the_force_beyond_gravity_and_never_speeds_up_past_it():
    config = ControllerConfig()
    envelope = TrajectoryLimits(config.workspace_min, config.workspace_max, max_force=2.0,
                                max_speed=0.05)
    gravity = np.array([0.0, 0.0, config.gravity_axis_mass * GRAVITY])
    law = BilateralController(config)
    for _ in range(50):
        law.step_idle('follower', [0.1, 0.1, 0.02])    # at rest, holding gravity
    # close to the reference: exactly the unlimited command
    sample = ([0.1002, 0.1, 0.0199], [0.01, 0.0, 0.0], [0.0, 0.0, -0.5])
    free = law.motion_copy(*sample)
    assert np.array_equal(law.motion_copy(*sample, envelope=envelope), free)
    assert not law.last_saturation.envelope
    # 5 cm behind the reference and 2 cm above it: 2 N beyond gravity at most, per axis
    far = ([0.15, 0.1, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert np.abs(law.motion_copy(*far) - gravity).max() > 10.0
    tau = law.motion_copy(*far, envelope=envelope)
    np.testing.assert_allclose(tau, gravity + [2.0, 0.0, -2.0], atol=1e-12)
    assert law.last_saturation.envelope and not law.last_saturation.force
    # moving at 0.2 m/s in +x: no force that pushes it faster, braking is allowed
    for k in range(1, 100):
        law.follower.update([0.1 + 0.2 * k * config.period, 0.1, 0.02], gravity)
    assert law.follower.observer_velocity[0] > 0.19
    assert law.motion_copy(*far, envelope=envelope)[0] == 0.0
    behind = ([0.1, 0.1, 0.02], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert law.motion_copy(*behind, envelope=envelope)[0] == -2.0
