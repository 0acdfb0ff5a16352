"""check-driver catches a lying driver (issue 29 item 6): the MuJoCo sim_robot over DDS with one
lie at its ROS interface (mo2mo_ros/testing/lying_drivers.py) FAILS the check, on the point that
measures it and with the lie named in that point's line; the honest driver, follower and leader,
passes every point on the same (busy) machine.

The lies are those a suspicious user slipped past the check before (19/19 points each): velocity
or force with the wrong sign, force in mN or kgf, x and y swapped (in the state; and in the
state and the command), z offset by 40 mm, every 4th state 150 ms late, state stamps 40 ms late
(of the driver's /clock) and readings 40 ms older than their stamps."""
import pytest

from mo2mo_ros.testing.lying_drivers import lying_driver
from mo2mo_ros.tools.check_driver import main

#: lie -> (the point that must FAIL, words its line must hold)
CAUGHT = {
    'velocity sign': ('velocity is d position / dt', 'sign is flipped'),
    'force sign': ('external_force reads the contact force [N] (units, signs)', 'sign is flipped'),
    'force in mN': ('external_force reads the contact force [N] (units, signs)', 'x1000'),
    'force in kgf': ('external_force reads the contact force [N] (units, signs)', 'kgf'),
    'x and y swapped': ('a push on each axis moves that axis, positive (order, signs)',
                        'x and y swapped'),
    'x and y swapped, commands too': (
        'each axis moves its URDF mass within x1.31 (axis identity)', 'axes swapped'),
    'z offset 40 mm': ('positions at the end stops are the URDF limits within 3 mm (offsets)',
                       'offset of +40'),
    'every 4th state 150 ms late': ('next state within max latency of its command',
                                    'every 4th state'),
    'stamps 40 ms late': ("state stamps are the driver's /clock (sim time)", '+40.0 ms off the clock'),
    'readings 40 ms stale': ('readings are of their stamps (push -> response lag)',
                             'ms older than their stamps'),
}
#: the probe moves the robot for ~1,200 periods: a driver late by 150 ms every 4th one would take
#: minutes, so its timing is checked without it
NO_PROBE = {'every 4th state 150 ms late'}


def check(capsys, role, *extra):
    code = main(['--role', role, '--periods', '40', '--timeout', '20', *extra])
    out = capsys.readouterr().out
    lines = {line[6:].split(': ')[0]: line for line in out.splitlines()
             if line[:4] in ('PASS', 'FAIL')}
    return code, lines, out


@pytest.mark.parametrize('role', ['follower', 'leader'])
def test_the_honest_driver_passes_every_point(ros, capsys, role):
    lying_driver(ros, None, role=role)
    code, lines, out = check(capsys, role)
    assert code == 0, out
    assert all(line.startswith('PASS') for line in lines.values()), out
    for point in ('probe completed', 'readings are of their stamps (push -> response lag)',
                  'positions at the end stops are the URDF limits within 3 mm (offsets)',
                  'next state within max latency of its command'):
        assert point in lines, out


@pytest.mark.parametrize('lie', sorted(CAUGHT))
def test_a_lying_driver_fails_naming_the_lie(ros, capsys, lie):
    lying_driver(ros, lie)
    code, lines, out = check(capsys, 'follower', *(['--no-probe'] if lie in NO_PROBE else []))
    point, words = CAUGHT[lie]
    assert code == 1, out
    assert point in lines and lines[point].startswith('FAIL'), out
    assert words in lines[point], out
    # only what the lie touches: the stamps, the frame and the TF stay right
    for honest in ('stamps advance by the control period', 'frame_id is the role',
                   '/tf_static places follower/base_link under world'):
        assert lines[honest].startswith('PASS'), out


@pytest.mark.parametrize('lie', ['force sign', 'force in kgf'])
def test_a_lying_leader_fails_on_the_hand_wrench(ros, capsys, lie):
    lying_driver(ros, lie, role='leader')
    code, lines, out = check(capsys, 'leader')
    point = 'external_force reads the hand wrench it is sent [N] (units, signs)'
    assert code == 1 and lines[point].startswith('FAIL'), out
    assert CAUGHT[lie][1] in lines[point], out
