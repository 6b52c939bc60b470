"""NAV_DELAY's clock: how long ArduCopter waits, from the command as AP_Mission stores it.

- ``AP_Mission::mavlink_int_to_mission_cmd`` (MAV_CMD_NAV_DELAY): ``seconds`` = param1 (float),
  ``hour_utc``/``min_utc``/``sec_utc`` = param2..4 stored as int8 (-1 = not given).
- ``ModeAuto::do_nav_delay``: seconds > 0 is a relative delay of (uint32)(seconds × 1000) ms,
  the product in float32;
  otherwise an absolute one, ``AP_RTC::get_time_utc(hour, min, sec, 0)`` ms from now.
  It announces "Delaying N sec" (N = the wait in whole seconds).
- ``AP_RTC::get_time_utc``: the largest field given (hour, then min, then sec, then the ms
  that do_nav_delay always passes as 0) sets the period: when the target has passed in that
  period, the wait runs to its next occurrence (next day for an hour, next hour for a
  minute, next minute for a second). So NAV_DELAY(0, -1, -1, -1) waits for the next whole
  UTC second (up to 1 s), not "no delay"; and an absolute time of day missed by 1 ms waits
  a day. The clock is UTC (``get_system_clock_utc``); RTC_TZ_MIN only shifts local time.
- ``ModeAuto::verify_nav_delay``: complete at the first check after more than the wait has
  elapsed (``millis() - start > max``).
Our code, written from reading those functions (GPLv3: nothing copied).
"""

from __future__ import annotations

import math

import numpy as np

DAY_MS = 24 * 3600 * 1000


def _int8(value: float) -> int:
    """A float param stored in an int8 field (C conversion truncates toward zero)."""
    v = math.trunc(value) if math.isfinite(value) else 0
    return ((v + 128) % 256) - 128


def get_time_utc_ms(hour: int, minute: int, sec: int, ms: int, now_utc_ms: int) -> int:
    """``AP_RTC::get_time_utc``: the wait from now to the next occurrence of a UTC time of day.

    Parameters
    ----------
    hour, minute, sec, ms : int
        The time of day, UTC; -1 is a field not given. The largest field given sets the
        period in which a passed target rolls over (a day, an hour, a minute, a second).
    now_utc_ms : int
        Now, milliseconds since the Unix epoch.

    Returns
    -------
    int
        The wait in milliseconds (0 when no field is given), as the firmware's uint32.
    """
    if hour != -1:
        largest = 4
    elif minute != -1:
        largest = 3
    elif sec != -1:
        largest = 2
    elif ms != -1:
        largest = 1
    else:
        return 0
    day_ms = now_utc_ms % DAY_MS
    cur_h, rem = divmod(day_ms, 3600 * 1000)
    cur_m, rem = divmod(rem, 60 * 1000)
    cur_s, cur_ms = divmod(rem, 1000)
    total = ms - cur_ms
    if largest == 1 and total < 0:
        return total + 1000
    total += (sec - cur_s) * 1000 if largest >= 2 else 0
    if largest == 2 and total < 0:
        return total + 60 * 1000
    total += (minute - cur_m) * 60 * 1000 if largest >= 3 else 0
    if largest == 3 and total < 0:
        return total + 3600 * 1000
    total += (hour - cur_h) * 3600 * 1000 if largest >= 4 else 0
    if largest == 4 and total < 0:
        return total + DAY_MS
    return total & 0xFFFFFFFF


def nav_delay_ms(p1: float, p2: float, p3: float, p4: float, now_utc_ms: int) -> int:
    """``ModeAuto::do_nav_delay``: the wait a NAV_DELAY started at ``now_utc_ms`` sets.

    Parameters
    ----------
    p1 : float
        Seconds to wait (> 0: a relative delay; otherwise the delay is absolute).
    p2, p3, p4 : float
        The UTC hour, minute and second of an absolute delay, stored as int8 (-1: not given).
    now_utc_ms : int
        When the NAV_DELAY starts, milliseconds since the Unix epoch.

    Returns
    -------
    int
        The wait in milliseconds: (uint32)(float32 p1 x 1000), or ``get_time_utc_ms``.
    """
    seconds = np.float32(p1)
    if seconds > 0.0:
        # ``seconds * 1000`` is a float (float32) product in do_nav_delay, then truncated
        return int(np.float32(seconds * np.float32(1000.0))) & 0xFFFFFFFF
    return get_time_utc_ms(_int8(p2), _int8(p3), _int8(p4), 0, now_utc_ms)


def nav_delay_is_absolute(p1: float) -> bool:
    """A NAV_DELAY with param1 ``p1`` waits for a UTC time of day (p1 not > 0), not seconds."""
    return not float(p1) > 0.0


def nav_delay_end_s(start_s: float, wait_ms: int, loop_dt_s: float) -> float:
    """``verify_nav_delay``: the first loop tick after more than ``wait_ms`` has elapsed.

    Parameters
    ----------
    start_s : float
        When the NAV_DELAY started, seconds on the show's time line.
    wait_ms : int
        The wait it set (``nav_delay_ms``), milliseconds.
    loop_dt_s : float
        The main loop's period, seconds (1/400 at SCHED_LOOP_RATE 400).

    Returns
    -------
    float
        When the NAV_DELAY completes, seconds on the same time line.
    """
    need = wait_ms / 1000.0
    ticks = math.floor(need / loop_dt_s + 1e-9) + 1
    return start_s + ticks * loop_dt_s
