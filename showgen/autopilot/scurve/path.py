"""``SCurve::calculate_path`` and the kinematic limits (``control.cpp``), vectorised.

The segment numbering and ArduPilot's float helpers every part of the S-curve model uses;
see the package docstring for what was read and how 4.6 differs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: ArduPilot's ``FLT_EPSILON`` tolerance of ``is_positive``/``is_zero``/``is_equal``.
FLT_EPS = 1.1920929e-07

N_SEG = 23
SEG_INIT = 0
SEG_ACCEL_MAX = 4  # 4.5 also names it SEG_TURN_IN (time_turn_in)
SEG_ACCEL_END = 7
SEG_SPEED_CHANGE_END = 14
SEG_CONST = 15  # 4.5 also names it SEG_TURN_OUT (time_turn_out); 4.6 SEG_DECEL_START
SEG_DECEL_END = 22

#: Segment types (SCurve::SegmentType).
CONSTANT_JERK, POSITIVE_JERK, NEGATIVE_JERK = 0, 1, 2


def _ap_min(a, b):
    """ArduPilot ``MIN(a, b)``: ``a < b ? a : b`` (a NaN in ``b`` wins, a NaN in ``a`` loses)."""
    return np.where(a < b, a, b)


def _ap_max(a, b):
    """ArduPilot ``MAX(a, b)``: ``a > b ? a : b``."""
    return np.where(a > b, a, b)


def _safe_sqrt(x):
    """ArduPilot ``safe_sqrt``: 0 for a negative or NaN argument."""
    x = np.asarray(x, dtype=float)
    return np.sqrt(np.where(x > 0.0, x, 0.0))


def _pow_pos(x, e):
    """``powf(x, e)`` for a non-integer ``e``: NaN for a negative base, like C."""
    x = np.asarray(x, dtype=float)
    return np.where(x >= 0.0, np.abs(x) ** e, np.nan)


# --------------------------------------------------------------------------------------------
# kinematic limits


def kinematic_limit(direction, max_xy, max_z_pos, max_z_neg) -> np.ndarray:
    """Largest magnitude along ``direction`` (..., 3; z up) within per-axis limits.

    ``libraries/AP_Math/control.cpp`` ``kinematic_limit``: the horizontal part may not exceed
    ``max_xy`` and the vertical part ``max_z_pos`` (climbing) or ``max_z_neg`` (descending).
    Zero if the direction or any limit is zero. Used for speed (WPNAV_SPEED, _UP, _DN) and
    acceleration (WPNAV_ACCEL, WPNAV_ACCEL_Z for both up and down) by
    ``SCurve::set_kinematic_limits`` and ``SCurve::set_speed_max``.
    """
    d = np.asarray(direction, dtype=float)
    max_xy = np.abs(np.asarray(max_xy, dtype=float))
    max_up = np.abs(np.asarray(max_z_pos, dtype=float))
    max_dn = np.abs(np.asarray(max_z_neg, dtype=float))
    len_sq = np.sum(d * d, axis=-1)
    norm = np.sqrt(len_sq)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = d / np.where(norm > 0.0, norm, 1.0)[..., None]
        xy = np.hypot(u[..., 0], u[..., 1])
        z = u[..., 2]
        vertical = np.where(z >= FLT_EPS, max_up, max_dn)
        slope = z / np.where(np.abs(xy) < FLT_EPS, 1.0, xy)
        up_bound = np.abs(slope) < max_up / max_xy
        dn_bound = np.abs(slope) < max_dn / max_xy
        lateral = max_xy / np.where(np.abs(xy) < FLT_EPS, 1.0, xy)
        z_lim_up = np.abs(max_up / np.where(z == 0.0, 1.0, z))
        z_lim_dn = np.abs(max_dn / np.where(z == 0.0, 1.0, z))
        sloped = np.where(
            slope >= FLT_EPS,
            np.where(up_bound, lateral, z_lim_up),
            np.where(dn_bound, lateral, z_lim_dn),
        )
    out = np.where(np.abs(xy) < FLT_EPS, vertical, np.where(np.abs(z) < FLT_EPS, max_xy, sloped))
    zero = (
        (np.abs(len_sq) < FLT_EPS)
        | (np.abs(max_xy) < FLT_EPS)
        | (np.abs(max_up) < FLT_EPS)
        | (np.abs(max_dn) < FLT_EPS)
    )
    return np.where(zero, 0.0, out)


# --------------------------------------------------------------------------------------------
# calculate_path


@dataclass(frozen=True)
class PathTimes:
    """``SCurve::calculate_path`` outputs: jerk peak and the four segment durations."""

    jerk_msss: np.ndarray  # Jm_out: peak of the raised-cosine jerk (may be lowered)
    tj_s: np.ndarray  # raised-cosine jerk rise (and fall) time
    t2_s: np.ndarray  # constant-jerk time while accelerating
    t4_s: np.ndarray  # constant-acceleration time
    t6_s: np.ndarray  # constant-jerk time while the acceleration falls back (= t2)


def _t4_for(v0, vm, am, jm, tj, length):
    """Constant-acceleration time of ``calculate_path`` (solutions 2 and 7).

    The smaller of the time that reaches ``vm`` — ``dV = am*tj + am^2/jm + am*t4`` — and the
    time whose phase covers ``length``: with ``c = tj + am/jm`` the phase lasts ``2c + t4``
    and, by symmetry, covers ``(v0 + v1)/2`` times that, a quadratic in ``t4`` whose larger
    root is taken (the same quadratic as ArduPilot's expanded closed form).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        t4_vel = -(v0 - vm + am * tj + am * am / jm) / am
        c = tj + am / jm
        b = v0 + 1.5 * am * c
        disc = b * b - 2.0 * am * (2.0 * c * v0 + am * c * c - length)
        root = _safe_sqrt(disc)
        t4_len = _ap_max((-b + root) / am, (-b - root) / am)
        return _ap_max(_ap_min(t4_vel, t4_len), 0.0)


def calculate_path(snap, jerk, v0, accel, vel, length) -> PathTimes:
    """Segment times of a speed change from ``v0`` towards ``vel`` within ``length``.

    ``libraries/AP_Math/SCurve.cpp`` ``SCurve::calculate_path`` (vectorised; all arguments
    broadcast). ``snap`` Sm (m/s^4), ``jerk`` Jm (m/s^3), ``accel`` Am (m/s^2), ``vel`` Vm
    (m/s), ``length`` L (m, half the leg when building one). ``tj = Jm*pi/(2*Sm)``; then:

    - if even the raised-cosine pulses alone (``|At| < Jm*tj``, ``At`` the acceleration
      allowed by Am, by ``(Vm-V0)/(2tj)`` and by ``(L+4*V0*tj)/(4tj^2)``) overshoot: from rest
      ``tj`` shrinks to the smallest of itself, ``(L*pi/(8Sm))^(1/4)``,
      ``(Vm*pi/(4Sm))^(1/3)`` and ``sqrt(Am*pi/(2Sm))`` with ``Jm = 2*Sm*tj/pi`` and
      ``Am = Jm*tj``; from a speed, ``Am = At`` and ``Jm = Am/tj``. Then no constant parts
      if ``Vm <= V0 + 2*Am*tj`` or ``L <= 4*V0*tj + 4*Am*tj^2``, else a constant-
      acceleration part ``t4`` (solutions 0 and 2);
    - else if the speed or the length cannot hold the full acceleration: ``Am`` drops to the
      root of ``Am*tj + Am^2/Jm = Vm - V0`` or the (Cardano) root of the distance cubic,
      ``t2 = t6 = Am/Jm - tj``, ``t4 = 0`` (solution 5);
    - else ``t2 = t6 = Am/Jm - tj`` and ``t4`` as in :func:`_t4_for` (solution 7).

    Invalid inputs (a limit or L not positive), ``V0 >= Vm``: all zero. A non-finite or
    negative result zeroes Jm, t2, t4, t6 (tj stays), as ArduPilot does.
    """
    Sm, Jm, V0, Am, Vm, L = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (snap, jerk, v0, accel, vel, length))
    )
    ok_in = (Sm >= FLT_EPS) & (Jm >= FLT_EPS) & (Am >= FLT_EPS) & (Vm >= FLT_EPS) & (L >= FLT_EPS)
    moving = ok_in & ~(V0 >= Vm)
    pi = math.pi
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        tj0 = Jm * pi / (2.0 * Sm)
        At = _ap_min(_ap_min(Am, (Vm - V0) / (2.0 * tj0)), (L + 4.0 * V0 * tj0) / (4.0 * tj0 * tj0))
        low = np.abs(At) < Jm * tj0

        # solutions 0 / 2: not even the full raised-cosine jerk
        from_rest = np.abs(V0) < FLT_EPS
        tj_r = _ap_min(
            _ap_min(
                _ap_min(tj0, _pow_pos(L * pi / (8.0 * Sm), 0.25)),
                _pow_pos(Vm * pi / (4.0 * Sm), 1.0 / 3.0),
            ),
            _safe_sqrt(Am * pi / (2.0 * Sm)),
        )
        jm_r = 2.0 * Sm * tj_r / pi
        tj_lo = np.where(from_rest, tj_r, tj0)
        jm_lo = np.where(from_rest, jm_r, At / tj0)
        am_lo = np.where(from_rest, jm_r * tj_r, At)
        no_const = (Vm <= V0 + 2.0 * am_lo * tj_lo) | (
            L <= 4.0 * V0 * tj_lo + 4.0 * am_lo * tj_lo**2
        )
        t4_lo = np.where(no_const, 0.0, _t4_for(V0, Vm, am_lo, jm_lo, tj_lo, L))

        # solutions 5 / 7: full jerk reached
        short = (Vm < V0 + Am * tj0 + Am * Am / Jm) | (
            L
            < (Am**3 + Am * Jm * (2.0 * V0 + 2.0 * Am * tj0)) / (Jm * Jm)
            + 2.0 * V0 * tj0
            + Am * tj0 * tj0
        )
        # speed bound: Am*tj + Am^2/Jm = Vm - V0
        s = _safe_sqrt((4.0 * (Vm - V0) + Jm * tj0 * tj0) / Jm)
        am_vel = _ap_max(-0.5 * Jm * (tj0 + s), -0.5 * Jm * (tj0 - s))
        # length bound: (tj + A/Jm) * (2*V0 + A*tj + A^2/Jm) = L, cubic in A, Cardano's root
        jt = Jm * tj0
        p = jt * jt / 9.0 - 2.0 * Jm * V0 / 3.0
        r = (
            Jm * Jm * L / 2.0
            - 8.0 * jt**3 / 27.0
            + jt * (jt * jt + 2.0 * Jm * V0) / 3.0
            - Jm * Jm * V0 * tj0
        )
        cr = _pow_pos(_safe_sqrt(r * r - p**3) + r, 1.0 / 3.0)
        am_len = -2.0 * jt / 3.0 + p / cr + cr
        am5 = _ap_min(_ap_min(Am, am_vel), am_len)
        am_hi = np.where(short, am5, Am)
        t2_hi = am_hi / Jm - tj0
        t4_hi = np.where(short, 0.0, _t4_for(V0, Vm, Am, Jm, tj0, L))

        tj = np.where(low, tj_lo, tj0)
        jm = np.where(low, jm_lo, Jm)
        t2 = np.where(low, 0.0, t2_hi)
        t4 = np.where(low, t4_lo, t4_hi)

    bad = ~np.isfinite(jm) | (jm <= -FLT_EPS) | ~np.isfinite(tj) | (tj <= -FLT_EPS)
    bad |= ~np.isfinite(t2) | (t2 <= -FLT_EPS) | ~np.isfinite(t4) | (t4 <= -FLT_EPS)
    jm = np.where(bad, 0.0, jm)
    t2 = np.where(bad, 0.0, t2)
    t4 = np.where(bad, 0.0, t4)
    zero = np.zeros_like(Sm)
    return PathTimes(
        jerk_msss=np.where(moving, jm, zero),
        tj_s=np.where(moving, tj, zero),
        t2_s=np.where(moving, t2, zero),
        t4_s=np.where(moving, t4, zero),
        t6_s=np.where(moving, t2, zero),
    )
