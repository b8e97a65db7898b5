"""The PPO update's thread count: kept by default, dropped to one when another process slows the update."""

import math

import pytest

from tsigl.rl.threads import UpdateThreads


def test_a_slowed_update_drops_to_one_thread_and_stays_there():
    u = UpdateThreads(2)
    for s in (0.50, 0.52, 0.49):
        u.record(s)
        assert u.n == 2
    u.record(1.40)  # under 3 x the median 0.50: still 2
    assert u.n == 2
    u.record(7.6)  # 15 x the median, as two threads beside a busy process measured
    assert u.n == 1 and "7.60 s" in u.why and "0.51 s" in u.why  # median of the four before
    for s in (9.0, 0.3, 20.0):
        u.record(s)
    assert u.n == 1


def test_small_updates_never_trip_it_and_a_given_count_is_kept():
    u = UpdateThreads(2)
    for s in (0.002, 0.002, 0.002, 0.05):  # 25 x the median, but only 48 ms more: timer noise, not a core
        u.record(s)
    assert u.n == 2
    fixed = UpdateThreads(2, slow_factor=math.inf)
    for s in (0.5, 0.5, 0.5, 60.0):
        fixed.record(s)
    assert fixed.n == 2


def test_it_needs_three_updates_before_judging():
    u = UpdateThreads(2)
    u.record(0.5)
    u.record(0.5)
    u.record(9.0)  # only two to compare with
    assert u.n == 2


@pytest.mark.parametrize("kw, msg", [({"n": 0}, "positive integer"), ({"n": True}, "positive integer"),
                                     ({"n": 2, "slow_factor": 1.0}, "slow_factor"),
                                     ({"n": 2, "min_excess_s": -1}, "min_excess_s")])
def test_bad_settings_are_one_line_errors(kw, msg):
    with pytest.raises(ValueError, match=msg):
        UpdateThreads(**kw)
