"""NAV_DELAY's clock against figures worked out by hand from ArduPilot 4.5.5.

``ModeAuto::do_nav_delay``: p1 > 0 is relative, ``(uint32)(p1 * 1000)`` ms; otherwise
``AP_RTC::get_time_utc(hour, min, sec, 0)``: the largest field given (hour > min > sec > the
ms, always 0) sets the period; a target already passed in that period waits for its next
occurrence. ``verify_nav_delay``: done at the first 400 Hz tick with ``now - start > wait``.
``AP_Mission::mavlink_int_to_mission_cmd``: p2..p4 stored as int8 (C truncation).
"""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pytest

from showgen.autopilot import auto, clock
from showgen.autopilot.params import NOMINAL_LIFTOFF_S, CopterParams, Corner

DAY_MS = 24 * 3600 * 1000


def _utc_ms(h: int, m: int, s: int, ms: int = 0) -> int:
    """ms since the epoch of 2026-12-31 hh:mm:ss.ms UTC."""
    day = dt.datetime(2026, 12, 31, tzinfo=dt.UTC)
    return int(day.timestamp() * 1000) + ((h * 60 + m) * 60 + s) * 1000 + ms


def _fly_one_delay(p: tuple[float, float, float, float], now_ms: int) -> auto.DelayRecord:
    """A mission of its home and one NAV_DELAY, started (AUTO entered) at t = 0 = now_ms."""
    cmds = [
        auto.Command(0, auto.MAV_CMD_NAV_WAYPOINT),
        auto.Command(1, auto.MAV_CMD_NAV_DELAY, *p),
    ]
    corner = Corner("nominal", CopterParams(), NOMINAL_LIFTOFF_S)
    flight = auto.fly_mission(cmds, np.zeros(3), corner, 0.0, now_ms)
    assert len(flight.delays) == 1
    return flight.delays[0]


def test_absolute_delay_started_10_25_s_early_waits_10250_ms():
    """Now 19:59:59.750, target 20:00:10 (largest field: hour).
    total = (0 - 750) + (10 - 59)*1000 + (0 - 59)*60000 + (20 - 19)*3600000
          = -750 - 49000 - 3540000 + 3600000 = 10250 ms >= 0: no wrap.
    verify_nav_delay: ticks of 2.5 ms; 4100 ticks = 10250 ms is not > 10250, so the 4101st
    tick ends it: 10.2525 s after the start. "Delaying 10 sec" (10250 // 1000)."""
    now = _utc_ms(19, 59, 59, 750)
    assert clock.nav_delay_ms(-1.0, 20, 0, 10, now) == 10250
    assert clock.nav_delay_end_s(0.0, 10250, 0.0025) == pytest.approx(10.2525, abs=1e-9)
    rec = _fly_one_delay((-1.0, 20, 0, 10), now)
    assert rec.absolute
    assert rec.wait_s == pytest.approx(10.25, abs=1e-9)
    assert rec.t_end_s == pytest.approx(10.2525, abs=1e-9)
    assert rec.announced == "Delaying 10 sec"


def test_absolute_delay_missed_by_1_ms_waits_a_day_less_1_ms():
    """Now 20:00:10.001, target 20:00:10: total = (0 - 1) + 0 + 0 + 0 = -1 < 0 with the hour
    the largest field: -1 + 86400000 = 86399999 ms ("Delaying 86399 sec")."""
    now = _utc_ms(20, 0, 10, 1)
    assert clock.nav_delay_ms(-1.0, 20, 0, 10, now) == DAY_MS - 1
    rec = _fly_one_delay((-1.0, 20, 0, 10), now)
    assert rec.wait_s == pytest.approx(86399.999, abs=1e-9)
    assert rec.announced == "Delaying 86399 sec"
    # exactly on time: 0 ms, done at the first tick (0 ms elapsed is not > 0 -> 1 tick)
    assert clock.nav_delay_ms(-1.0, 20, 0, 10, _utc_ms(20, 0, 10)) == 0
    assert clock.nav_delay_end_s(5.0, 0, 0.0025) == pytest.approx(5.0025, abs=1e-12)


@pytest.mark.parametrize(
    ("now_ms_of_second", "wait"),
    [(750, 250), (1, 999), (0, 0), (999, 1)],
)
def test_nav_delay_zero_with_no_fields_waits_for_the_next_whole_second(now_ms_of_second, wait):
    """NAV_DELAY(0, -1, -1, -1): p1 = 0 is not > 0, so absolute; get_time_utc(-1, -1, -1, 0):
    the ms (0) is the largest field: total = 0 - curr_ms, and if < 0, + 1000. At .750 that
    is 250 ms; at .001, 999 ms; at .000, 0 — never "no delay" on average."""
    now = _utc_ms(20, 0, 7, now_ms_of_second)
    assert clock.nav_delay_ms(0.0, -1, -1, -1, now) == wait
    assert clock.nav_delay_ms(-1.0, -1, -1, -1, now) == wait  # p1 -1: the same rule
    assert _fly_one_delay((0.0, -1, -1, -1), now).wait_s == pytest.approx(wait / 1000.0)


def test_minute_only_field_wraps_within_the_hour():
    """NAV_DELAY(-1, -1, 5, 0): minute 5 second 0 of any hour (largest field: minute).
    At 20:07:00.000: (0-0) + (0-0)*1000 + (5-7)*60000 = -120000 < 0 -> + 3600000 = 3480000
    ms (58 min, not a day). At 20:04:59.500: -500 + (0-59)*1000 + (5-4)*60000 = 500 ms.
    Seconds only, NAV_DELAY(-1, -1, -1, 30) at 20:00:45: -15000 + 60000 = 45000 ms."""
    assert clock.nav_delay_ms(-1.0, -1, 5, 0, _utc_ms(20, 7, 0)) == 3_480_000
    assert clock.nav_delay_ms(-1.0, -1, 5, 0, _utc_ms(20, 4, 59, 500)) == 500
    assert clock.nav_delay_ms(-1.0, -1, -1, 30, _utc_ms(20, 0, 45)) == 45_000
    assert clock.nav_delay_ms(-1.0, -1, -1, 30, _utc_ms(23, 59, 15)) == 15_000


def test_relative_delay_is_p1_seconds_in_whole_ms():
    """p1 2.5 > 0: relative, 2.5 * 1000 = 2500 ms ("Delaying 2 sec"); the fields are
    ignored. verify: 1000 ticks = 2500 ms is not > 2500, so 1001 ticks = 2.5025 s."""
    now = _utc_ms(20, 0, 0, 123)
    assert clock.nav_delay_ms(2.5, 20, 0, 10, now) == 2500
    rec = _fly_one_delay((2.5, -1, -1, -1), now)
    assert not rec.absolute
    assert rec.wait_s == pytest.approx(2.5)
    assert rec.t_end_s == pytest.approx(2.5025, abs=1e-9)
    assert rec.announced == "Delaying 2 sec"
    assert clock.nav_delay_is_absolute(0.0) and clock.nav_delay_is_absolute(-1.0)
    assert not clock.nav_delay_is_absolute(0.001)


def test_time_fields_are_stored_as_int8_truncated():
    """hour_utc/min_utc/sec_utc are int8_t: a float param is truncated toward zero, so
    NAV_DELAY(-1, 20.9, 0.99, 10.7) is 20:00:10, and -0.5 becomes 0 (not "not given");
    -1.5 becomes -1 (not given)."""
    now = _utc_ms(19, 59, 59, 750)
    assert clock.nav_delay_ms(-1.0, 20.9, 0.99, 10.7, now) == 10250
    # min -0.5 -> 0 (given): the same as 20:00:10
    assert clock.nav_delay_ms(-1.0, 20, -0.5, 10, now) == 10250
    # sec -1.5 -> -1: 20:00 with sec (-1 - 59)*1000 counted as given by the hour's branch
    # (get_time_utc adds (sec - curr_sec) whenever a larger field is given): 10250 - 11000
    assert clock.nav_delay_ms(-1.0, 20, 0, -1.5, now) == 10250 - 11000 + DAY_MS
    assert clock._int8(20.9) == 20 and clock._int8(-0.5) == 0 and clock._int8(-1.5) == -1
    assert clock._int8(math.nan) == 0


def test_relative_delay_product_is_a_float_product():
    """float32(0.009) = 0.0089999996; times 1000 = 8.9999996, which rounds to the float
    9.0 (float spacing there is 9.5e-7): (uint32) 9.0f = 9 ms."""
    for p1, want in ((0.009, 9), (0.019, 19), (0.029, 29)):
        f = float(np.float32(p1))
        assert int(np.float32(f) * np.float32(1000.0)) == want
        assert clock.nav_delay_ms(f, -1, -1, -1, 0) == want
