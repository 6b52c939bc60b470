"""The 23-segment table of a leg (``SCurve::add_segments``) and its closed-form
evaluation (``SCurve::get_jerk_accel_vel_pos_at_time``), vectorised over legs."""

from __future__ import annotations

import math

import numpy as np

from .path import (
    CONSTANT_JERK,
    FLT_EPS,
    N_SEG,
    NEGATIVE_JERK,
    POSITIVE_JERK,
    SEG_ACCEL_END,
    SEG_CONST,
    SEG_DECEL_END,
    SEG_SPEED_CHANGE_END,
    _ap_max,
    calculate_path,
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
