"""How fast this machine runs the robot loop now: what the suite's hang guards scale by.

A graph test's wall time is set by the loop's own work (two MuJoCo steps with sensors and the
bilateral law a period, bench/bench_control_loop.py's 'work alone'), so a machine that runs that
work at a tenth of the reference rate needs ten times the wall time. hang_guard() turns a test's
budget, in seconds on the reference machine, into its timeout here, measured when the test starts
(ROS-free; about 0.05 s):

    timeout = hang_guard(300)    # 300 s at REFERENCE_RATE, 1,500 s at a fifth of it
"""
from __future__ import annotations

import time

#: [periods/s] the loop's own work on the README's host, idle (bench_control_loop 'work alone':
#: 4,000-6,000); the slower end, so that the reference machine's scale is about 1
REFERENCE_RATE = 4000.0
#: [s] how long one measurement runs the work
MEASURE_S = 0.05
#: a measurement is reused this long [s] (the load changes over minutes, not between two tests)
REUSE_S = 30.0
#: the longest any hang guard waits, whatever the scale [s]: a suite must end
CEILING_S = 3600.0

_loop = None
_last: tuple[float, float] | None = None   # (when [s, monotonic], rate [periods/s])


def _work():
    """One period of the loop's work, as robot_loop runs it: read -> update -> write."""
    global _loop
    if _loop is None:
        from mo2mo_ros.control.law import BilateralController, ControllerConfig
        from mo2mo_ros.control.loop import BILATERAL, ControlLoop, Outputs
        from mo2mo_ros.robots.robot import MujocoRobot
        from mo2mo_ros.robots.robot_model import HOME
        robots = {role: MujocoRobot(role, home=HOME) for role in ('leader', 'follower')}
        answers = {}

        class Direct(Outputs):
            def command(self, role, stamp_ns, force, observer):
                answers[role] = force
        loop = ControlLoop(BilateralController(ControllerConfig()), outputs=Direct())
        loop.set_mode(BILATERAL)

        def period():
            readings = {role: robot.read() for role, robot in robots.items()}
            loop.update(readings['leader'].stamp_ns,
                        {role: r.position for role, r in readings.items()}, time.monotonic())
            for role, robot in robots.items():
                robot.write(answers[role])
        _loop = period
    return _loop


def loop_rate(seconds: float = MEASURE_S) -> float:
    """[periods/s] the loop's own work run for `seconds` of wall time, now."""
    period = _work()
    period()   # the first call builds the law's caches
    start = time.perf_counter()
    n, deadline = 0, start + seconds
    while True:
        for _ in range(10):
            period()
        n += 10
        now = time.perf_counter()
        if now >= deadline:
            return n / (now - start)


def slowdown() -> float:
    """How many times slower than the reference this machine runs the loop now (>= 1)."""
    global _last
    now = time.monotonic()
    if _last is None or now - _last[0] > REUSE_S:
        _last = (now, loop_rate())
    return max(1.0, REFERENCE_RATE / _last[1])


def hang_guard(budget_s: float) -> float:
    """[s] the timeout here of a wait that takes at most budget_s on the reference machine."""
    return min(CEILING_S, budget_s * slowdown())
