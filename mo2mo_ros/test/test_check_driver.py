"""check-driver (tools/check_driver.py) against real drivers over DDS, without its probe (the
probe and the lies it catches: red_team/test_lying_drivers.py): the MuJoCo sim_robot passes
every point of docs/driver_contract.md; a driver that answers late, one that publishes millimetres,
one whose stamp is frozen, one whose /tf is frozen and one without /tf each fail, naming the
point."""
import pytest

from mo2mo_ros.testing.lying_drivers import lying_driver
from mo2mo_ros.tools.check_driver import main


def driver(ros, fault=None):
    return lying_driver(ros, fault)


def check(capsys, periods, probe=False):
    code = main(['--role', 'follower', '--periods', str(periods), '--timeout', '20',
                 *([] if probe else ['--no-probe'])])
    out = capsys.readouterr().out
    return code, {line.split(':')[0][6:]: line[:4] for line in out.splitlines()
                  if line[:4] in ('PASS', 'FAIL')}, out


def test_the_mujoco_driver_passes_every_point(ros, capsys):
    driver(ros)
    code, points, out = check(capsys, 200)
    assert code == 0, out
    assert len(points) >= 18 and set(points.values()) == {'PASS'}, out
    assert '(--no-probe: signs, units, axes, offsets unchecked)' in out, out
    for point in ('robot_description published (latched URDF)',
                  '/tf_static places follower/base_link under world',
                  '/tf joint frames stamped like the states, advancing',
                  "TF frames are robot_description's links, namespaced"):
        assert points[point] == 'PASS', out


def test_a_driver_with_a_frozen_stamp_fails(ros, capsys):
    driver(ros, 'frozen stamp')
    code, points, out = check(capsys, 50)
    assert code == 1 and points['stamp not frozen'] == 'FAIL', out
    assert points['state advances with the commands'] == 'FAIL', out


def test_a_driver_in_millimetres_fails(ros, capsys):
    driver(ros, 'millimetres')
    code, points, out = check(capsys, 50)
    assert code == 1, out
    assert points['position in metres, within the joint ranges'] == 'FAIL', out
    assert points['stamps advance by the control period'] == 'PASS', out   # only the units


def test_a_late_driver_fails(ros, capsys):
    driver(ros, 'late')
    code, points, out = check(capsys, 30)
    assert code == 1, out
    assert points['next state within max latency of its command'] == 'FAIL', out
    assert points['position in metres, within the joint ranges'] == 'PASS', out


@pytest.mark.parametrize('fault', ['frozen tf', 'no tf'])
def test_a_driver_with_a_frozen_or_missing_tf_fails(ros, capsys, fault):
    driver(ros, fault)
    code, points, out = check(capsys, 50)
    assert code == 1, out
    assert points['/tf joint frames stamped like the states, advancing'] == 'FAIL', out
    assert points['stamp not frozen'] == 'PASS', out                  # only the TF
    assert points['/tf_static places follower/base_link under world'] == 'PASS', out
    # the moving joints' frames are missing from TF without /tf; frozen, they are there
    frames = "TF frames are robot_description's links, namespaced"
    assert points[frames] == ('FAIL' if fault == 'no tf' else 'PASS'), out
