"""The lossy lockstep reaches its end on a slow machine (issue 29, item 9): a state left
unanswered is re-announced once after republish_period, then at doubling intervals, never faster
than the loop's own recent period, never slower than the ceiling (core/reannounce.py). A fixed
5 ms re-announcement on a loop that ran 14 ms a period fired every period before its answer
could come; each one relayed and answered again slowed the loop further."""
import pytest

from mo2mo_ros.core.reannounce import RTT_FACTOR, Reannouncer


def test_a_lost_message_costs_one_reannouncement_after_the_base_period():
    r = Reannouncer(0.005, 0.25)
    r.advanced(10.0)
    assert not r.due(10.004, published=10.0)
    assert r.due(10.005, published=10.0)


def test_reannouncements_of_one_state_back_off_to_the_ceiling():
    r = Reannouncer(0.005, 0.25)
    r.advanced(0.0)
    intervals = []
    for _ in range(10):
        intervals.append(r.interval())
        r.announced()
    assert intervals[:4] == pytest.approx([0.005, 0.01, 0.02, 0.04])
    assert max(intervals) == 0.25 and intervals[-1] == 0.25
    r.advanced(0.001)            # the loop advanced: the next state starts again at the base
    assert r.interval() == pytest.approx(0.005)


def test_a_slow_loop_is_not_reannounced_faster_than_it_runs():
    r = Reannouncer(0.005, 0.25)
    now = 0.0
    for _ in range(400):         # a loop that advances every 14 ms of wall time
        now += 0.014
        r.advanced(now)
    assert r.interval() == pytest.approx(RTT_FACTOR * 0.014, rel=0.05)
    assert not r.due(now + 0.014, published=now)     # its answer may still be on its way


def test_periods_that_waited_for_a_repair_do_not_lengthen_the_round_trip():
    r = Reannouncer(0.005, 0.25)
    now = 0.0
    for k in range(400):         # 4 ms a period; every other period lost a message
        if k % 2:
            r.announced()        # re-announced once, answered 5 ms later
            now += 0.005
        now += 0.004
        r.advanced(now)
    assert r.interval() == pytest.approx(RTT_FACTOR * 0.004, rel=0.05)
    # a pause of minutes is not a period: the average stays within the ceiling
    r.advanced(now + 600.0)
    assert r.interval() <= 0.25


def test_impossible_settings_are_refused():
    with pytest.raises(ValueError, match='ceiling'):
        Reannouncer(0.5, 0.25)
    with pytest.raises(ValueError):
        Reannouncer(0.0, 0.25)
