"""BrushRobot's hardware-like sensors (SensorConfig), on the real MuJoCo model."""
import math

import numpy as np
import pytest

from mo2mo_ros.robots.robot_model import BrushRobot, SensorConfig

N_STEPS = 10   # physics steps per control period: 1 ms at the model's 100 us timestep
PRESS = np.array([0.3, -0.2, -2.0])   # actuator force [N]: slides the brush while pressing on paper


def drive(robot, periods, start=0):
    """A deterministic, varying command sequence; the brush writes on the paper."""
    for k in range(start, start + periods):
        robot.step(PRESS * (1.0 + 0.5 * math.sin(0.01 * k)), n_steps=N_STEPS)


def record(robot, periods):
    rows = []
    for k in range(periods):
        drive(robot, 1, start=k)
        rows.append(np.concatenate([robot.measured_position, robot.measured_velocity,
                                    robot.measured_external_force]))
    return np.array(rows)


def writing_robot(sensors, **kwargs):
    return BrushRobot(True, sensors=sensors, home=(0.05, 0.05, 0.0), **kwargs)


def test_defaults_and_units():
    config = SensorConfig()
    assert (config.encoder_resolution, config.encoder_noise, config.force_noise, config.seed) == \
        (1e-6, 0.2e-6, 0.02, 0)


def test_encoder_reading_is_on_the_quantisation_grid_and_near_the_truth():
    config = SensorConfig(encoder_resolution=1e-6, encoder_noise=0.2e-6, seed=3)
    robot = writing_robot(config)
    rng = np.random.Generator(np.random.PCG64(3))
    bound = config.encoder_resolution / 2 + 5 * config.encoder_noise
    for k in range(300):
        normals = rng.standard_normal(6)   # reset's sample first, then one per step()
        truth = robot.position
        measured = robot.measured_position
        steps = measured / config.encoder_resolution
        np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-6)
        assert np.all(np.abs(measured - truth) <= bound)
        # exactly the documented formula, with 3 encoder normals then 3 force normals per sample
        expected = np.round((truth + config.encoder_noise * normals[:3]) /
                            config.encoder_resolution) * config.encoder_resolution
        np.testing.assert_array_equal(measured, expected)
        drive(robot, 1, start=k)
    assert robot.data.ncon > 0 and robot.external_force[2] > 1.0   # it did write on the paper


def test_same_seed_same_numbers_other_seed_other_numbers():
    a = record(writing_robot(SensorConfig(seed=7)), 200)
    b = record(writing_robot(SensorConfig(seed=7)), 200)
    c = record(writing_robot(SensorConfig(seed=8)), 200)
    np.testing.assert_array_equal(a, b)
    assert np.mean(a[:, 6:] != c[:, 6:]) > 0.99   # force noise differs nearly everywhere
    assert np.any(a[:, :3] != c[:, :3])


def test_reading_draws_no_noise():
    reader, silent = writing_robot(SensorConfig(seed=1)), writing_robot(SensorConfig(seed=1))
    for k in range(50):
        drive(reader, 1, start=k)
        drive(silent, 1, start=k)
        first = (reader.measured_position, reader.measured_velocity, reader.measured_external_force)
        for _ in range(3):
            again = (reader.measured_position, reader.measured_velocity,
                     reader.measured_external_force)
            for x, y in zip(first, again, strict=True):
                np.testing.assert_array_equal(x, y)
        first[0][:] = np.nan   # the returned arrays are copies
    np.testing.assert_array_equal(reader.measured_position, silent.measured_position)
    np.testing.assert_array_equal(reader.measured_velocity, silent.measured_velocity)
    np.testing.assert_array_equal(reader.measured_external_force, silent.measured_external_force)


def test_velocity_is_the_backward_difference_of_encoder_readings():
    robot = writing_robot(SensorConfig(seed=2))
    np.testing.assert_array_equal(robot.measured_velocity, np.zeros(3))   # right after reset
    previous, previous_truth = robot.measured_position, robot.position
    bound = 2 * (0.5e-6 + 5 * 0.2e-6)   # two readings, each within res/2 + 5 sigma
    for n_steps in (10, 10, 3, 1, 25) * 20:
        robot.step(PRESS, n_steps=n_steps)
        current, truth, elapsed = robot.measured_position, robot.position, n_steps * robot.timestep
        np.testing.assert_array_equal(robot.measured_velocity, (current - previous) / elapsed)
        assert np.all(np.abs(robot.measured_velocity - (truth - previous_truth) / elapsed)
                      <= bound / elapsed)
        previous, previous_truth = current, truth
    robot.reset((0.04, 0.06, 0.01))
    np.testing.assert_array_equal(robot.measured_velocity, np.zeros(3))
    assert np.all(np.abs(robot.measured_position - (0.04, 0.06, 0.01)) <= 0.5e-6 + 5 * 0.2e-6)


def test_zero_steps_take_no_sample():
    robot = writing_robot(SensorConfig(seed=4))
    drive(robot, 5)
    position, force = robot.measured_position, robot.measured_external_force
    robot.step(PRESS, n_steps=0)
    np.testing.assert_array_equal(robot.measured_position, position)
    np.testing.assert_array_equal(robot.measured_external_force, force)


def test_force_noise_is_white_with_the_configured_std():
    config = SensorConfig(force_noise=0.02, seed=5)
    leader = BrushRobot(False, sensors=config)   # no paper: the true force is the hand's, exactly
    follower = writing_robot(config)
    errors = {'leader': [], 'follower': []}
    for k in range(2000):
        hand = np.array([0.5 * math.sin(0.003 * k), 0.2, -0.1])
        leader.step(np.zeros(3), hand, n_steps=N_STEPS)
        drive(follower, 1, start=k)
        errors['leader'].append(leader.measured_external_force - leader.external_force)
        errors['follower'].append(follower.measured_external_force - follower.external_force)
    for name, error in errors.items():
        error = np.array(error)
        np.testing.assert_allclose(error.std(axis=0), config.force_noise, rtol=0.1, err_msg=name)
        assert np.all(np.abs(error.mean(axis=0)) < 4 * config.force_noise / np.sqrt(len(error)))
        lag1 = np.mean(error[1:] * error[:-1], axis=0) / error.var(axis=0)
        assert np.all(np.abs(lag1) < 0.1), name   # white: no correlation between periods


def test_ideal_sensors_are_the_ground_truth_exactly():
    ideal, noisy = writing_robot(None), writing_robot(SensorConfig(seed=9))
    for k in range(200):
        drive(ideal, 1, start=k)
        drive(noisy, 1, start=k)
        np.testing.assert_array_equal(ideal.measured_position, ideal.position)
        np.testing.assert_array_equal(ideal.measured_velocity, ideal.velocity)
        np.testing.assert_array_equal(ideal.measured_external_force, ideal.external_force)
        # sensors only observe: the physics is the same bit for bit
        np.testing.assert_array_equal(noisy.position, ideal.position)
        np.testing.assert_array_equal(noisy.velocity, ideal.velocity)
        np.testing.assert_array_equal(noisy.external_force, ideal.external_force)
    assert ideal.sensors is None


def test_noise_free_unquantised_config_reads_the_truth():
    robot = writing_robot(SensorConfig(encoder_resolution=0, encoder_noise=0, force_noise=0))
    for k in range(20):
        drive(robot, 1, start=k)
        np.testing.assert_array_equal(robot.measured_position, robot.position)
        np.testing.assert_array_equal(robot.measured_external_force, robot.external_force)


@pytest.mark.parametrize('field', ['encoder_resolution', 'encoder_noise', 'force_noise'])
@pytest.mark.parametrize('value', [-1e-6, math.nan, math.inf, -math.inf, '1e-6', None, True])
def test_invalid_values_are_rejected(field, value):
    with pytest.raises(ValueError, match=field):
        SensorConfig(**{field: value})


@pytest.mark.parametrize('seed', [-1, 1.5, '0', None, True])
def test_invalid_seed_is_rejected(seed):
    with pytest.raises(ValueError, match='seed'):
        SensorConfig(seed=seed)


def test_zero_is_valid():
    SensorConfig(encoder_resolution=0, encoder_noise=0, force_noise=0, seed=0)
    SensorConfig(seed=np.int64(3), force_noise=np.float64(0.1))
