"""One straight leg as ArduCopter 4.5 builds and flies it: ``libraries/AP_Math/SCurve.cpp``.

A leg is 23 time segments (``SCurve::add_segments``): 0 the initial state, 1-7 the
acceleration S-curve, 8-14 a speed-change S-curve (empty unless ``set_speed_max`` fills it),
15 cruise, 16-22 the deceleration S-curve. Jerk is a raised cosine rising over ``tj`` (snap
limited), held, and falling over ``tj``; each segment stores its end time, acceleration,
velocity and position, and its type and reference jerk. Segment durations come from
``SCurve::calculate_path`` for half the leg, so a leg too short to reach its speed (or its
acceleration, or even its full jerk) is shortened there, exactly as ArduPilot does.

Written from reading ArduPilot (GPLv3) at Copter-4.5.5; no code is copied. Units are SI
(m, s) — SCurve itself is unit-agnostic (ArduPilot feeds it cm) — and ArduPilot's float
tolerances (``FLT_EPSILON`` in ``is_positive``/``is_zero``/``is_equal``) are applied as-is to
our values (in m they are 100x tighter than in ArduPilot's cm; no practical difference).
ArduPilot's ``MIN``/``MAX`` are ``a < b ? a : b`` / ``a > b ? a : b``; ``_ap_min``/``_ap_max``
keep their NaN behaviour, which ArduPilot's validity checks rely on.

Differences from 4.6 (checked at ``36b0bfb708``): ``calculate_path``, ``add_segments`` and
``set_speed_max`` are unchanged (4.6 still has the ``powf(x, 1/3)`` integer-exponent quirk
noted in :meth:`SCurve.set_speed_max`); only ``advance_target_along_track`` differs (see
``wpnav``). ArduPilot master fixes the exponent to ``1.0f/3.0f``.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, fields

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


# --------------------------------------------------------------------------------------------
# segment table


class _Table:
    """Mutable segment table, shape (..., 23) per field; the builder behind both legs.

    Methods follow ``SCurve::add_segment_const_jerk`` / ``add_segment_incr_jerk`` /
    ``add_segment_decr_jerk`` / ``add_segments_jerk``: each writes segment ``i`` from the
    end state of segment ``i - 1`` and returns ``i + 1``; a duration that is not positive
    copies the previous end state as a constant-jerk segment.
    """

    def __init__(self, shape: tuple[int, ...]):
        full = (*shape, N_SEG)
        self.typ = np.zeros(full, dtype=np.int8)
        self.jref = np.zeros(full)
        self.T = np.zeros(full)
        self.A = np.zeros(full)
        self.V = np.zeros(full)
        self.P = np.zeros(full)

    def copy(self) -> _Table:
        out = _Table.__new__(_Table)
        for k in ("typ", "jref", "T", "A", "V", "P"):
            setattr(out, k, getattr(self, k).copy())
        return out

    def _prev(self, i: int):
        return self.T[..., i - 1], self.A[..., i - 1], self.V[..., i - 1], self.P[..., i - 1]

    def put(self, i: int, typ, jref, T, A, V, P) -> int:
        self.typ[..., i] = typ
        self.jref[..., i] = jref
        self.T[..., i] = T
        self.A[..., i] = A
        self.V[..., i] = V
        self.P[..., i] = P
        return i + 1

    def const(self, i: int, dur, j0) -> int:
        T0, A0, V0, P0 = self._prev(i)
        d = np.where(np.asarray(dur) >= FLT_EPS, dur, 0.0)
        return self.put(
            i,
            CONSTANT_JERK,
            j0,
            T0 + d,
            A0 + j0 * d,
            V0 + A0 * d + 0.5 * j0 * d * d,
            P0 + V0 * d + 0.5 * A0 * d * d + j0 * d**3 / 6.0,
        )

    @staticmethod
    def _cos_terms(d, jm):
        beta = math.pi / d
        alpha = 0.5 * jm
        at = alpha * d
        vt = alpha * (0.5 * d * d - 2.0 / beta**2)
        pt = alpha * (-d / beta**2 + d**3 / 6.0)
        return beta, alpha, at, vt, pt

    def incr(self, i: int, tj, jm) -> int:
        T0, A0, V0, P0 = self._prev(i)
        pos = np.asarray(tj) >= FLT_EPS
        d = np.where(pos, tj, 1.0)
        _, _, at, vt, pt = self._cos_terms(d, jm)
        return self.put(
            i,
            np.where(pos, POSITIVE_JERK, CONSTANT_JERK),
            np.where(pos, jm, 0.0),
            np.where(pos, T0 + d, T0),
            np.where(pos, A0 + at, A0),
            np.where(pos, V0 + A0 * d + vt, V0),
            np.where(pos, P0 + V0 * d + 0.5 * A0 * d * d + pt, P0),
        )

    def decr(self, i: int, tj, jm) -> int:
        T0, A0, V0, P0 = self._prev(i)
        pos = np.asarray(tj) >= FLT_EPS
        d = np.where(pos, tj, 1.0)
        beta, alpha, at, vt, pt = self._cos_terms(d, jm)
        p2t = alpha * (-2.0 * d / beta**2 + 4.0 * d**3 / 3.0)
        a = (A0 - at) + jm * d
        v = (V0 - vt) + (A0 - at) * d + jm * d * d
        p = (P0 - pt) + (V0 - vt) * d + 0.5 * (A0 - at) * d * d + p2t
        return self.put(
            i,
            np.where(pos, NEGATIVE_JERK, CONSTANT_JERK),
            np.where(pos, jm, 0.0),
            np.where(pos, T0 + d, T0),
            np.where(pos, a, A0),
            np.where(pos, v, V0),
            np.where(pos, p, P0),
        )

    def jerk3(self, i: int, tj, jm, tcj) -> int:
        """``add_segments_jerk``: raised-cosine rise, constant jerk ``tcj``, raised-cosine fall."""
        i = self.incr(i, tj, jm)
        i = self.const(i, tcj, jm)
        return self.decr(i, tj, jm)

    def fill(self, lo: int, hi: int, src: int) -> None:
        """Segments ``lo..hi`` become empty copies of ``src``'s end (zero acceleration)."""
        for i in range(lo, hi + 1):
            self.put(
                i, CONSTANT_JERK, 0.0, self.T[..., src], 0.0, self.V[..., src], self.P[..., src]
            )

    def shift_const_to(self, pend) -> None:
        """Lengthen cruise (segment 15) so the leg ends at ``pend`` (never shortens it)."""
        dp = _ap_max(0.0, pend - self.P[..., SEG_DECEL_END])
        with np.errstate(divide="ignore", invalid="ignore"):
            t15 = dp / self.V[..., SEG_CONST]
        self.T[..., SEG_CONST:] += np.asarray(t15)[..., None]
        self.P[..., SEG_CONST:] += np.asarray(dp)[..., None]

    def valid(self) -> np.ndarray:
        """``SCurve::valid`` (all 23 segments present): finite, speeds not negative,
        time and position non-decreasing, last acceleration zero."""
        fin = (
            np.isfinite(self.jref).all(-1)
            & np.isfinite(self.T).all(-1)
            & np.isfinite(self.A).all(-1)
            & np.isfinite(self.V).all(-1)
            & np.isfinite(self.P).all(-1)
        )
        with np.errstate(invalid="ignore"):
            ok = fin & ~(self.V <= -FLT_EPS).any(-1)
            ok &= ~(np.diff(self.T, axis=-1) <= -FLT_EPS).any(-1)
            ok &= ~(np.diff(self.P, axis=-1) <= -FLT_EPS).any(-1)
            ok &= np.abs(self.A[..., -1]) < FLT_EPS
        return ok

    def add_segments(self, length, snap, jerk, accel, vel) -> None:
        """``SCurve::add_segments``: rest-to-rest leg of ``length`` (segment 0 already set).

        The acceleration half comes from ``calculate_path`` for ``length/2`` from rest;
        segments 8-14 are empty; cruise lasts ``max(0, (L - 2*P14)/V14)``; deceleration
        mirrors acceleration. Lengths that are zero leave the table alone.
        """
        pt = calculate_path(snap, jerk, 0.0, accel, vel, 0.5 * np.asarray(length))
        jm, tj = pt.jerk_msss, pt.tj_s
        i = self.jerk3(1, tj, jm, pt.t2_s)
        i = self.const(i, pt.t4_s, 0.0)
        i = self.jerk3(i, tj, -jm, pt.t6_s)
        self.A[..., SEG_ACCEL_END] = 0.0
        for _ in range(7):
            i = self.const(i, 0.0, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t15 = _ap_max(
                0.0,
                (length - 2.0 * self.P[..., SEG_SPEED_CHANGE_END])
                / self.V[..., SEG_SPEED_CHANGE_END],
            )
        i = self.const(i, t15, 0.0)
        i = self.jerk3(i, tj, -jm, pt.t6_s)
        i = self.const(i, pt.t4_s, 0.0)
        i = self.jerk3(i, tj, jm, pt.t2_s)
        self.A[..., SEG_DECEL_END] = 0.0
        self.V[..., SEG_DECEL_END] = 0.0


def _eval_coeffs(tab: _Table):
    """Per-row coefficients of ``SCurve::get_jerk_accel_vel_pos_at_time`` (..., 24).

    Row ``k`` is what applies when ``k`` segment end times are <= t: row 0 holds segment 0's
    state with zero jerk, rows 1-22 segment ``k`` from segment ``k-1``'s end state, row 23
    segment 22's state with zero jerk. Every row is one closed form (see :func:`_javp`):
    constant jerk ``jc`` plus a raised cosine ``alpha*(1 - cos(beta*(tau + phi)))``, which
    is ``calc_javp_for_segment_const_jerk`` (alpha = 0), ``calc_javp_for_segment_incr_jerk``
    (phi = 0) and ``calc_javp_for_segment_decr_jerk`` (phi = tj, the state offset by the
    rise terms) in one.
    """
    sh = tab.T.shape[:-1]
    n = N_SEG + 1
    t0, a0, v0, p0 = (np.zeros((*sh, n)) for _ in range(4))
    jc, alpha, phi = (np.zeros((*sh, n)) for _ in range(3))
    beta = np.ones((*sh, n))
    t0[..., 1:] = tab.T
    a0[..., 1:] = tab.A
    v0[..., 1:] = tab.V
    p0[..., 1:] = tab.P
    t0[..., 0], a0[..., 0], v0[..., 0], p0[..., 0] = (
        tab.T[..., 0],
        tab.A[..., 0],
        tab.V[..., 0],
        tab.P[..., 0],
    )
    # rows 1..22 use segment k's type, jerk and duration
    typ = tab.typ[..., 1:]
    jm = tab.jref[..., 1:]
    tj = tab.T[..., 1:] - tab.T[..., :-1]
    trig = (typ != CONSTANT_JERK) & (tj >= FLT_EPS)
    d = np.where(trig, tj, 1.0)
    al = np.where(trig, 0.5 * jm, 0.0)
    be = np.where(trig, math.pi / d, 1.0)
    dec = trig & (typ == NEGATIVE_JERK)
    at = al * d
    vt = al * (0.5 * d * d - 2.0 / be**2)
    pt = al * (-d / be**2 + d**3 / 6.0)
    sl = (..., slice(1, N_SEG))
    jc[sl] = np.where(typ == CONSTANT_JERK, jm, 0.0)
    alpha[sl] = al
    beta[sl] = be
    phi[sl] = np.where(dec, d, 0.0)
    a0[sl] = a0[sl] - np.where(dec, at, 0.0)
    v0[sl] = v0[sl] - np.where(dec, vt, 0.0)
    p0[sl] = p0[sl] - np.where(dec, pt, 0.0)
    return t0, jc, alpha, beta, phi, a0, v0, p0


def _javp(tau, jc, alpha, beta, phi, a0, v0, p0, sin, cos):
    """Jerk, acceleration, velocity and position ``tau`` after a row's start (see _eval_coeffs)."""
    s = tau + phi
    sb = sin(beta * s)
    cb = cos(beta * s)
    k2 = alpha / (beta * beta)
    j = jc + alpha * (1.0 - cb)
    a = a0 + jc * tau + alpha * s - (alpha / beta) * sb
    v = v0 + a0 * tau + 0.5 * jc * tau * tau + 0.5 * alpha * s * s + k2 * (cb - 1.0)
    return j, a, v, _position(tau, s, sb, k2, jc, alpha, beta, a0, v0, p0)


def _position(tau, s, sb, k2, jc, alpha, beta, a0, v0, p0):
    """The position term of :func:`_javp` (``s = tau + phi``, ``sb = sin(beta s)``,
    ``k2 = alpha / beta^2``)."""
    return (
        p0
        + v0 * tau
        + 0.5 * a0 * tau * tau
        + jc * tau**3 / 6.0
        - k2 * s
        + alpha * s**3 / 6.0
        + (k2 / beta) * sb
    )


def _p_only(tau, jc, alpha, beta, phi, a0, v0, p0, sin):
    """Position alone, the same arithmetic as :func:`_javp`'s."""
    s = tau + phi
    return _position(tau, s, sin(beta * s), alpha / (beta * beta), jc, alpha, beta, a0, v0, p0)


# --------------------------------------------------------------------------------------------
# many legs at once


@dataclass(frozen=True)
class LegSample:
    """Along-track state at sampled times, each (M, T): m, m/s, m/s^2, m/s^3."""

    pos_m: np.ndarray
    vel_ms: np.ndarray
    accel_mss: np.ndarray
    jerk_msss: np.ndarray


@dataclass(frozen=True)
class SCurveLegs:
    """M rest-to-rest legs as ``SCurve::calculate_track`` builds them, and their sampling.

    Segment arrays are (M, 23): ``end_time_s``, ``seg_type`` (CONSTANT/POSITIVE/NEGATIVE_JERK),
    ``jerk_ref_msss``, ``end_accel_mss``, ``end_vel_ms``, ``end_pos_m``. The along-track
    limits the leg was built with are (M,): ``speed_ms`` (vel_max), ``accel_mss``
    (accel_max), ``jerk_msss``, ``snap_mssss``; ``length_m``; ``unit`` (M, 3) the track
    direction (zeros when built from lengths). ``valid`` is False where ArduPilot would
    have left the leg as a zero-length path (zero length, a zero limit, or a table
    ``SCurve::valid`` rejects): such a leg has duration 0 and never leaves its origin.
    """

    end_time_s: np.ndarray
    seg_type: np.ndarray
    jerk_ref_msss: np.ndarray
    end_accel_mss: np.ndarray
    end_vel_ms: np.ndarray
    end_pos_m: np.ndarray
    length_m: np.ndarray
    speed_ms: np.ndarray
    accel_mss: np.ndarray
    jerk_msss: np.ndarray
    snap_mssss: np.ndarray
    unit: np.ndarray
    valid: np.ndarray

    @property
    def duration_s(self) -> np.ndarray:
        """(M,) ``SCurve::time_end``: end time of segment 22."""
        return self.end_time_s[:, SEG_DECEL_END]

    @property
    def peak_speed_ms(self) -> np.ndarray:
        """(M,) speed held in cruise (end of segment 14); below ``speed_ms`` on short legs."""
        return self.end_vel_ms[:, SEG_SPEED_CHANGE_END]

    @property
    def accel_end_s(self) -> np.ndarray:
        """(M,) ``SCurve::get_accel_finished_time``: end of the acceleration S-curve."""
        return self.end_time_s[:, SEG_ACCEL_END]

    @property
    def decel_start_s(self) -> np.ndarray:
        """(M,) end of cruise (4.5 ``time_turn_out``, 4.6 ``time_decel_start``)."""
        return self.end_time_s[:, SEG_CONST]

    def take(self, index: slice | np.ndarray) -> SCurveLegs:
        """The legs ``index`` picks (a slice, indices or a mask)."""
        return SCurveLegs(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def _table(self) -> _Table:
        tab = _Table.__new__(_Table)
        tab.typ, tab.jref, tab.T = self.seg_type, self.jerk_ref_msss, self.end_time_s
        tab.A, tab.V, tab.P = self.end_accel_mss, self.end_vel_ms, self.end_pos_m
        return tab

    def sample(self, t_s, *, chunk_elems: int = 1 << 16) -> LegSample:
        """State at times ``t_s`` (M,) or (M, T) from each leg's start.

        ``SCurve::move_from_time_pos_vel_accel`` / ``get_jerk_accel_vel_pos_at_time``: the
        active segment is the first whose end time exceeds t (before 0: segment 0's state;
        after the end: segment 22's); position is clipped at 0 below. Vectorised over
        legs and times (rows are processed in chunks of about ``chunk_elems`` samples).
        """
        out = self._evaluate(t_s, chunk_elems, everything=True)
        return LegSample(pos_m=out[0], vel_ms=out[1], accel_mss=out[2], jerk_msss=out[3])

    def sample_pos(self, t_s, *, chunk_elems: int = 1 << 16) -> np.ndarray:
        """``sample(t_s).pos_m`` alone (the same values; less work)."""
        return self._evaluate(t_s, chunk_elems, everything=False)[0]

    def _evaluate(self, t_s, chunk_elems: int, everything: bool) -> list[np.ndarray]:
        t = np.asarray(t_s, dtype=float)
        m = self.end_time_s.shape[0]
        squeeze = t.ndim == 1
        if squeeze:
            t = t[:, None]
        if t.shape[0] != m:
            t = np.broadcast_to(t, (m, t.shape[-1]))
        nt = t.shape[1]
        table = np.stack(_eval_coeffs(self._table()), axis=0).reshape(8, -1)  # (8, M*24)
        out = [np.empty((m, nt)) for _ in range(4 if everything else 1)]
        rows = max(1, chunk_elems // max(nt, 1))
        for lo in range(0, m, rows):
            hi = min(m, lo + rows)
            et = self.end_time_s[lo:hi]
            tt = t[lo:hi]
            span = float(max(np.max(et, initial=0.0), 0.0)) + 4.0
            off = np.arange(hi - lo, dtype=float)[:, None] * span
            q = np.clip(tt, -1.0, span - 2.0) + off
            # rows kept apart by ``span``: one sorted search finds every sample's segment;
            # count of end times <= t in row r is idx - 23 r, its coefficient row 24 r + k
            idx = np.searchsorted((et + off).ravel(), q.ravel(), side="right").reshape(q.shape)
            idx += np.arange(hi - lo)[:, None] + lo * (N_SEG + 1)
            c = table[:, idx]  # (8, rows, T), each coefficient contiguous
            if everything:
                j, a, v, p = _javp(tt - c[0], *c[1:], np.sin, np.cos)
                out[1][lo:hi], out[2][lo:hi], out[3][lo:hi] = v, a, j
            else:
                p = _p_only(tt - c[0], *c[1:], np.sin)
            out[0][lo:hi] = np.maximum(p, 0.0)
        if squeeze:
            out = [x[:, 0] for x in out]
        return out


def _legs_from(length, vel, accel, jerk, snap, unit) -> SCurveLegs:
    """``SCurve::calculate_track`` after the kinematic limits: checks, add_segments, valid."""
    length = np.asarray(length, dtype=float)
    m = length.shape[0]
    vel, accel, jerk, snap = (
        np.broadcast_to(np.asarray(x, dtype=float), (m,)) for x in (vel, accel, jerk, snap)
    )
    tab = _Table((m,))
    ok = ~(np.abs(length * length) < FLT_EPS) & (length > 0.0)
    ok &= (snap >= FLT_EPS) & (jerk >= FLT_EPS) & (accel >= FLT_EPS) & (vel >= FLT_EPS)
    safe = lambda x: np.where(ok, x, 1.0)  # noqa: E731
    tab.add_segments(safe(length), safe(snap), safe(jerk), safe(accel), safe(vel))
    ok &= tab.valid()
    for k in ("jref", "T", "A", "V", "P"):
        arr = getattr(tab, k)
        arr[~ok] = 0.0
    tab.typ[~ok] = CONSTANT_JERK
    return SCurveLegs(
        end_time_s=tab.T,
        seg_type=tab.typ,
        jerk_ref_msss=tab.jref,
        end_accel_mss=tab.A,
        end_vel_ms=tab.V,
        end_pos_m=tab.P,
        length_m=length.copy(),
        speed_ms=np.array(vel, dtype=float),
        accel_mss=np.array(accel, dtype=float),
        jerk_msss=np.array(jerk, dtype=float),
        snap_mssss=np.array(snap, dtype=float),
        unit=unit,
        valid=ok,
    )


def build_legs(length_m, speed_ms, accel_mss, jerk_msss, snap_mssss) -> SCurveLegs:
    """M rest-to-rest legs from along-track limits (arguments broadcast to (M,)).

    ``SCurve::calculate_track`` with the kinematic limits already applied: ``speed_ms``
    and ``accel_mss`` are the track's vel_max / accel_max (see :func:`track_limits`).
    """
    arrs = np.broadcast_arrays(
        *(
            np.asarray(x, dtype=float)
            for x in (length_m, speed_ms, accel_mss, jerk_msss, snap_mssss)
        )
    )
    flat = [np.atleast_1d(a).ravel() for a in arrs]
    return _legs_from(*flat, unit=np.zeros((flat[0].shape[0], 3)))


def track_limits(delta_m, speed_xy_ms, speed_up_ms, speed_down_ms, accel_xy_mss, accel_z_mss):
    """(speed, accel) along each track ``delta_m`` (..., 3; z up).

    ``SCurve::set_kinematic_limits``: :func:`kinematic_limit` of the speeds
    (WPNAV_SPEED, WPNAV_SPEED_UP, WPNAV_SPEED_DN) and of the accelerations (WPNAV_ACCEL,
    WPNAV_ACCEL_Z up and down).
    """
    speed = kinematic_limit(delta_m, speed_xy_ms, speed_up_ms, speed_down_ms)
    accel = kinematic_limit(delta_m, accel_xy_mss, accel_z_mss, accel_z_mss)
    return speed, accel


def build_tracks(
    origin_m,
    destination_m,
    speed_xy_ms,
    speed_up_ms,
    speed_down_ms,
    accel_xy_mss,
    accel_z_mss,
    jerk_msss,
    snap_mssss,
) -> SCurveLegs:
    """M legs between 3-D points (M, 3; z up): ``SCurve::calculate_track``, vectorised."""
    delta = np.asarray(destination_m, dtype=float) - np.asarray(origin_m, dtype=float)
    delta = np.atleast_2d(delta)
    speed, accel = track_limits(
        delta, speed_xy_ms, speed_up_ms, speed_down_ms, accel_xy_mss, accel_z_mss
    )
    length = np.linalg.norm(delta, axis=-1)
    unit = delta / np.where(length > 0.0, length, 1.0)[:, None]
    return _legs_from(length, speed, accel, jerk_msss, snap_mssss, unit=unit)


def leg_duration(length_m, speed_ms, accel_mss, jerk_msss, snap_mssss) -> np.ndarray:
    """Duration (s) of rest-to-rest legs; arguments broadcast. ``SCurve::time_end``."""
    legs = build_legs(length_m, speed_ms, accel_mss, jerk_msss, snap_mssss)
    shape = np.broadcast_shapes(
        *(np.shape(x) for x in (length_m, speed_ms, accel_mss, jerk_msss, snap_mssss))
    )
    return legs.duration_s.reshape(shape)


def track_durations(
    origin_m,
    destination_m,
    speed_xy_ms,
    speed_up_ms,
    speed_down_ms,
    accel_xy_mss,
    accel_z_mss,
    jerk_msss,
    snap_mssss,
) -> np.ndarray:
    """(M,) durations of the legs :func:`build_tracks` builds, without their tables (for
    searches that try many speeds; to about 1e-15 of the table's end time)."""
    delta = np.atleast_2d(
        np.asarray(destination_m, dtype=float) - np.asarray(origin_m, dtype=float)
    )
    speed, accel = track_limits(
        delta, speed_xy_ms, speed_up_ms, speed_down_ms, accel_xy_mss, accel_z_mss
    )
    return _duration_fast(np.linalg.norm(delta, axis=-1), speed, accel, jerk_msss, snap_mssss)


def _duration_fast(length, vel, accel, jerk, snap) -> np.ndarray:
    """Rest-to-rest duration from ``calculate_path`` alone (the table's, to rounding).

    The acceleration S-curve lasts ``T7 = 4*tj + t2 + t4 + t6`` and ends at
    ``V7 = Jm*(tj + t2)*(2*tj + t2 + t4)``; by its symmetry it covers ``V7*T7/2``, so
    ``add_segments``' cruise is ``max(0, L/V7 - T7)`` and the leg lasts
    ``T7 + max(T7, L/V7)``; 0 where the leg is invalid.
    """
    L, V, A, J, S = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (length, vel, accel, jerk, snap))
    )
    ok = (
        (L * L >= FLT_EPS)
        & (L > 0.0)
        & (S >= FLT_EPS)
        & (J >= FLT_EPS)
        & (A >= FLT_EPS)
        & (V >= FLT_EPS)
    )
    pt = calculate_path(S, J, 0.0, A, V, 0.5 * L)
    tj, t2, t4 = (np.where(x >= FLT_EPS, x, 0.0) for x in (pt.tj_s, pt.t2_s, pt.t4_s))
    t7 = 4.0 * tj + 2.0 * t2 + t4
    v7 = pt.jerk_msss * (tj + t2) * (2.0 * tj + t2 + t4)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = t7 + np.maximum(t7, L / v7)
    return np.where(ok & (v7 > 0.0), out, 0.0)


# --------------------------------------------------------------------------------------------
# one leg with its clock: the scalar twin used for fly-through and speed changes


class SCurve:
    """One leg with its own clock, mirroring ArduPilot's ``SCurve`` object (scalar).

    Built by :meth:`calculate_track`; ``time`` advances with ``move_from``/``move_to``;
    ``set_speed_max`` re-plans the rest of the leg. Positions are along-track (m); 3-D
    vectors use ``unit`` and ``track`` (z up).
    """

    def __init__(self) -> None:
        self.init()

    def init(self) -> None:
        """``SCurve::init``: a zero-length path (only segment 0), clock at 0."""
        self.snap_max = self.jerk_max = self.accel_max = self.vel_max = 0.0
        self.time = 0.0
        self.position_sq = 0.0
        self.num_segs = 1
        self.tab = _Table(())
        self.track = np.zeros(3)
        self.unit = np.zeros(3)
        self._refresh()

    def copy(self) -> SCurve:
        out = SCurve.__new__(SCurve)
        out.__dict__.update(self.__dict__)
        out.tab = self.tab.copy()
        out.track = self.track.copy()
        out.unit = self.unit.copy()
        return out

    @classmethod
    def calculate_track(
        cls,
        origin_m,
        destination_m,
        speed_xy_ms: float,
        speed_up_ms: float,
        speed_down_ms: float,
        accel_xy_mss: float,
        accel_z_mss: float,
        snap_mssss: float,
        jerk_msss: float,
    ) -> SCurve:
        """``SCurve::calculate_track`` (+ ``set_kinematic_limits``, ``add_segments``)."""
        leg = cls()
        delta = np.asarray(destination_m, dtype=float) - np.asarray(origin_m, dtype=float)
        if not np.any(delta) or abs(float(delta @ delta)) < FLT_EPS:
            return leg
        leg.snap_max, leg.jerk_max = float(snap_mssss), float(jerk_msss)
        sp, ac = track_limits(
            delta,
            abs(speed_xy_ms),
            abs(speed_up_ms),
            abs(speed_down_ms),
            abs(accel_xy_mss),
            abs(accel_z_mss),
        )
        leg.vel_max, leg.accel_max = float(sp), float(ac)
        if min(leg.snap_max, leg.jerk_max, leg.accel_max, leg.vel_max) < FLT_EPS:
            return leg  # ArduPilot: INTERNAL_ERROR, zero-length path
        leg.track = delta
        length = float(np.linalg.norm(delta))
        leg.unit = delta / length
        leg.tab.add_segments(length, leg.snap_max, leg.jerk_max, leg.accel_max, leg.vel_max)
        leg.num_segs = N_SEG
        if not bool(leg.tab.valid()):
            snap, jerk = leg.snap_max, leg.jerk_max
            leg.init()
            leg.snap_max, leg.jerk_max = snap, jerk
        leg._refresh()
        return leg

    # ---- evaluation -------------------------------------------------------------------------

    def _refresh(self) -> None:
        """Cache the table as Python lists for fast scalar evaluation."""
        self._t_end = self.tab.T.tolist()
        self._rows = [c.tolist() for c in _eval_coeffs(self.tab)]

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.track))

    def javp_at(self, t: float) -> tuple[float, float, float, float]:
        """``SCurve::get_jerk_accel_vel_pos_at_time`` (jerk, accel, vel, pos along track)."""
        if self.num_segs != N_SEG:
            return 0.0, 0.0, 0.0, 0.0
        k = bisect.bisect_right(self._t_end, t)
        r = self._rows
        j, a, v, p = _javp(
            t - r[0][k],
            r[1][k],
            r[2][k],
            r[3][k],
            r[4][k],
            r[5][k],
            r[6][k],
            r[7][k],
            math.sin,
            math.cos,
        )
        return j, a, v, max(0.0, p)

    def time_end(self) -> float:
        return float(self.tab.T[SEG_DECEL_END]) if self.num_segs == N_SEG else 0.0

    def time_remaining(self) -> float:
        return self.time_end() - self.time if self.num_segs == N_SEG else 0.0

    def time_accel_end(self) -> float:
        """End of segment 7 (4.6 ``time_accel_end``: the next leg's turn-in reference)."""
        return float(self.tab.T[SEG_ACCEL_END]) if self.num_segs == N_SEG else 0.0

    def time_turn_in(self) -> float:
        """4.5 ``SCurve::time_turn_in``: end of segment 4 (constant acceleration)."""
        return float(self.tab.T[SEG_ACCEL_MAX]) if self.num_segs == N_SEG else 0.0

    def time_turn_out(self) -> float:
        """4.5 ``time_turn_out`` / 4.6 ``time_decel_start``: end of segment 15 (cruise)."""
        return float(self.tab.T[SEG_CONST]) if self.num_segs == N_SEG else 0.0

    def finished(self) -> bool:
        """``SCurve::finished``: clock at the end, or position at the track's length."""
        return self.time >= self.time_end() or self.position_sq >= float(self.track @ self.track)

    def advance_time(self, dt: float) -> None:
        self.time = min(self.time + dt, self.time_end())

    def move_from(self, dt: float):
        """``move_from_pos_vel_accel``: advance the clock; (pos, vel, accel) 3-D from the origin."""
        self.advance_time(dt)
        _, a, v, p = self.javp_at(self.time)
        self.position_sq = p * p
        u = self.unit
        return u * p, u * v, u * a

    def move_to(self, dt: float):
        """``move_to_pos_vel_accel``: as :meth:`move_from` but position relative to the destination."""
        pos, vel, acc = self.move_from(dt)
        return pos - self.track, vel, acc

    def at_time(self, t: float):
        """``move_from_time_pos_vel_accel``: 3-D (pos, vel, accel) from the origin at ``t``."""
        _, a, v, p = self.javp_at(t)
        u = self.unit
        return u * p, u * v, u * a

    # ---- re-planning ------------------------------------------------------------------------

    def set_origin_speed_max(self, speed_ms: float) -> float:
        """``SCurve::set_origin_speed_max``: start the leg at up to ``speed_ms``; returns the
        speed used (at most the cruise speed). Rebuilds acceleration and deceleration."""
        if self.num_segs != N_SEG:
            return 0.0
        tab = self.tab
        if abs(float(tab.V[SEG_INIT]) - speed_ms) < FLT_EPS:
            return speed_ms
        vm = float(tab.V[SEG_ACCEL_END])
        length = self.length_m
        speed = min(speed_ms, vm)
        pt = calculate_path(self.snap_max, self.jerk_max, speed, self.accel_max, vm, 0.5 * length)
        tab.put(SEG_INIT, CONSTANT_JERK, 0.0, 0.0, 0.0, speed, 0.0)
        i = tab.jerk3(1, pt.tj_s, pt.jerk_msss, pt.t2_s)
        i = tab.const(i, pt.t4_s, 0.0)
        tab.jerk3(i, pt.tj_s, -pt.jerk_msss, pt.t6_s)
        tab.A[SEG_ACCEL_END] = 0.0
        dps = min(0.0, 0.5 * length - float(tab.P[SEG_ACCEL_END]))
        dt = dps / float(tab.V[SEG_ACCEL_END])
        tab.T[: SEG_ACCEL_END + 1] += dt
        tab.P[: SEG_ACCEL_END + 1] += dps
        tab.fill(SEG_ACCEL_END + 1, SEG_SPEED_CHANGE_END, SEG_ACCEL_END)
        tab.const(SEG_CONST, 0.0, 0.0)
        pt = calculate_path(
            self.snap_max, self.jerk_max, 0.0, self.accel_max, float(tab.V[SEG_CONST]), 0.5 * length
        )
        self._decel_and_close(pt, length)
        if not self._check():
            return 0.0
        return speed

    def set_destination_speed_max(self, speed_ms: float) -> None:
        """``SCurve::set_destination_speed_max``: end the leg at up to ``speed_ms``."""
        if self.num_segs != N_SEG:
            return
        tab = self.tab
        if abs(float(tab.V[SEG_DECEL_END]) - speed_ms) < FLT_EPS:
            return
        vm = float(tab.V[SEG_CONST])
        length = self.length_m
        speed = min(speed_ms, vm)
        pt = calculate_path(self.snap_max, self.jerk_max, speed, self.accel_max, vm, 0.5 * length)
        tab.const(SEG_CONST, 0.0, 0.0)
        self._decel_and_close(pt, length)
        self._check()

    def _decel_and_close(self, pt: PathTimes, pend: float) -> None:
        tab = self.tab
        i = tab.jerk3(SEG_CONST + 1, pt.tj_s, -pt.jerk_msss, pt.t6_s)
        i = tab.const(i, pt.t4_s, 0.0)
        tab.jerk3(i, pt.tj_s, pt.jerk_msss, pt.t2_s)
        tab.A[SEG_DECEL_END] = 0.0
        tab.V[SEG_DECEL_END] = max(0.0, float(tab.V[SEG_DECEL_END]))
        tab.shift_const_to(pend)

    def _check(self) -> bool:
        ok = bool(self.tab.valid())
        if not ok:
            self.init()  # ArduPilot: INTERNAL_ERROR and a zero-length path
        self._refresh()
        return ok

    def set_speed_max(self, speed_xy_ms: float, speed_up_ms: float, speed_down_ms: float) -> None:
        """``SCurve::set_speed_max`` (4.5): a new speed limit for the rest of the leg.

        What it does, by where the clock is (the leg's acceleration limit never changes):

        - zero-length leg, or the new track speed equal to the current one or zero: nothing;
        - otherwise ``vel_max`` takes the new track speed (so corner tests see it) but if
          deceleration has begun (t >= end of segment 15) the segments are left as they are;
        - t == 0: the whole leg is rebuilt at the new speed;
        - in the speed-change phase (segments 8-14): that phase is moved into the
          acceleration slots (1-7) so a new change can follow it;
        - in cruise: segments 0-14 collapse to the current state;
        - still within the constant-acceleration segment 4 and slowing down: the acceleration
          S-curve is re-planned to top out at ``max(Vmin, new speed)``, ``Vmin`` being what
          cutting segment 4 short at t still allows (a leg cannot slow below it before
          cruise), and the deceleration re-planned to match;
        - then a speed change 8-14 from the end-of-acceleration speed to the new one is
          planned over half the cruise distance, but only if it fits: slowing needs
          ``12*jerk_time < cruise_length/V7``, speeding up ``cruise_length/(12*jerk_time) > V7``
          (and then tops out at ``min(new, cruise_length/(12*jerk_time))``). In 4.5 and
          4.6 ``jerk_time = min(powf(x, 1/3), tj)`` with C integer ``1/3 == 0``, so
          ``jerk_time = min(1 s, Jm*pi/(2*Sm))``; master uses ``x**(1/3)``
          (``x = |dV|*pi/(4*Sm)``). When it does not fit the leg keeps its old cruise speed;
        - the deceleration is rebuilt from the cruise speed over the rest of the leg and the
          cruise lengthened so the leg still ends at its destination.
        """
        if self.num_segs != N_SEG:
            return
        tab = self.tab
        v_new = float(kinematic_limit(self.unit, speed_xy_ms, speed_up_ms, abs(speed_down_ms)))
        if abs(self.vel_max - v_new) < FLT_EPS or abs(v_new) < FLT_EPS:
            return
        self.vel_max = v_new
        t = self.time
        if t >= float(tab.T[SEG_CONST]):
            return
        Sm, Jm0, Am = self.snap_max, self.jerk_max, self.accel_max
        pend = float(tab.P[SEG_DECEL_END])
        vend = min(v_new, float(tab.V[SEG_DECEL_END]))

        if abs(t) < FLT_EPS:
            vstart = min(v_new, float(tab.V[SEG_INIT]))
            self.tab = tab = _Table(())
            tab.add_segments(pend, Sm, Jm0, Am, v_new)
            self._refresh()
            self.set_origin_speed_max(vstart)
            self.set_destination_speed_max(vend)
            self._refresh()  # ArduPilot runs no valid() check on this branch
            return

        if float(tab.T[SEG_ACCEL_END]) <= t <= float(tab.T[SEG_SPEED_CHANGE_END]):
            tab.put(
                SEG_INIT,
                CONSTANT_JERK,
                0.0,
                tab.T[SEG_ACCEL_END],
                tab.A[SEG_ACCEL_END],
                tab.V[SEG_ACCEL_END],
                tab.P[SEG_ACCEL_END],
            )
            for k in ("typ", "jref", "T", "A", "V", "P"):
                arr = getattr(tab, k)
                arr[SEG_INIT + 1 : SEG_ACCEL_END + 1] = arr[
                    SEG_ACCEL_END + 1 : SEG_SPEED_CHANGE_END + 1
                ].copy()
            tab.fill(SEG_ACCEL_END + 1, SEG_SPEED_CHANGE_END, SEG_ACCEL_END)
        elif float(tab.T[SEG_SPEED_CHANGE_END]) < t <= float(tab.T[SEG_CONST]):
            tab.put(
                SEG_INIT,
                CONSTANT_JERK,
                0.0,
                tab.T[SEG_SPEED_CHANGE_END],
                0.0,
                tab.V[SEG_SPEED_CHANGE_END],
                tab.P[SEG_SPEED_CHANGE_END],
            )
            _, _, vt, pt_ = self.javp_at(t)
            for i in range(SEG_INIT + 1, SEG_SPEED_CHANGE_END + 1):
                tab.put(i, CONSTANT_JERK, 0.0, t, 0.0, vt, pt_)

        seg4_len = float(tab.T[SEG_ACCEL_MAX] - tab.T[SEG_ACCEL_MAX - 1])
        if (
            t <= float(tab.T[SEG_ACCEL_MAX])
            and seg4_len >= FLT_EPS
            and v_new < float(tab.V[SEG_ACCEL_END])
            and float(tab.A[SEG_ACCEL_MAX]) >= FLT_EPS
        ):
            vstart = float(tab.V[SEG_INIT])
            vmin = float(tab.V[SEG_ACCEL_END]) - float(tab.A[SEG_ACCEL_MAX]) * (
                float(tab.T[SEG_ACCEL_MAX]) - max(t, float(tab.T[SEG_ACCEL_MAX - 1]))
            )
            vtop = max(vmin, v_new)
            p = calculate_path(Sm, Jm0, vstart, Am, vtop, 0.5 * pend)
            i = tab.jerk3(SEG_INIT + 1, p.tj_s, p.jerk_msss, p.t2_s)
            i = tab.const(i, p.t4_s, 0.0)
            tab.jerk3(i, p.tj_s, -p.jerk_msss, p.t6_s)
            tab.A[SEG_ACCEL_END] = 0.0
            tab.fill(SEG_ACCEL_END + 1, SEG_CONST, SEG_ACCEL_END)
            p = calculate_path(Sm, Jm0, 0.0, Am, vtop, 0.5 * pend)
            i = tab.jerk3(SEG_CONST + 1, p.tj_s, -p.jerk_msss, p.t6_s)
            i = tab.const(i, p.t4_s, 0.0)
            tab.jerk3(i, p.tj_s, p.jerk_msss, p.t2_s)
            tab.A[SEG_DECEL_END] = 0.0
            tab.V[SEG_DECEL_END] = max(0.0, float(tab.V[SEG_DECEL_END]))
            tab.shift_const_to(pend)

        tab.fill(SEG_ACCEL_END + 1, SEG_SPEED_CHANGE_END, SEG_ACCEL_END)
        v7 = float(tab.V[SEG_ACCEL_END])
        if abs(v_new - v7) >= FLT_EPS:
            cruise = float(tab.P[SEG_CONST] - tab.P[SEG_ACCEL_END])
            jerk_time = min(1.0, Jm0 * math.pi / (2.0 * Sm))  # powf(x, 1/3) == 1 in 4.5/4.6
            jm = tj = t2 = t4 = t6 = 0.0
            if v_new < v7 and jerk_time * 12.0 < cruise / v7:
                p = calculate_path(Sm, Jm0, v_new, Am, v7, 0.5 * cruise)
                jm, tj, t6, t4, t2 = (
                    -float(p.jerk_msss),
                    float(p.tj_s),
                    float(p.t2_s),
                    float(p.t4_s),
                    float(p.t6_s),
                )
            elif v_new > v7 and cruise / (jerk_time * 12.0) > v7:
                vm = min(v_new, cruise / (jerk_time * 12.0))
                p = calculate_path(Sm, Jm0, v7, Am, vm, 0.5 * cruise)
                jm, tj, t2, t4, t6 = (
                    float(p.jerk_msss),
                    float(p.tj_s),
                    float(p.t2_s),
                    float(p.t4_s),
                    float(p.t6_s),
                )
            if abs(jm) >= FLT_EPS and t2 > -FLT_EPS and t4 > -FLT_EPS and t6 > -FLT_EPS:
                i = tab.jerk3(SEG_ACCEL_END + 1, tj, jm, t2)
                i = tab.const(i, t4, 0.0)
                tab.jerk3(i, tj, -jm, t6)
                tab.A[SEG_SPEED_CHANGE_END] = 0.0

        v14 = float(tab.V[SEG_SPEED_CHANGE_END])
        vend = min(vend, v14)
        tab.const(SEG_CONST, 0.0, 0.0)
        if vend < v14:
            p = calculate_path(
                Sm, Jm0, vend, Am, float(tab.V[SEG_CONST]), pend - float(tab.P[SEG_CONST])
            )
            i = tab.jerk3(SEG_CONST + 1, p.tj_s, -p.jerk_msss, p.t6_s)
            i = tab.const(i, p.t4_s, 0.0)
            tab.jerk3(i, p.tj_s, p.jerk_msss, p.t2_s)
        else:
            tab.fill(SEG_CONST + 1, SEG_DECEL_END, SEG_CONST)
        tab.A[SEG_DECEL_END] = 0.0
        tab.V[SEG_DECEL_END] = max(0.0, float(tab.V[SEG_DECEL_END]))
        tab.shift_const_to(pend)
        self._check()
