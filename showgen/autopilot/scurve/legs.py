"""Many rest-to-rest legs at once: ``SCurve::calculate_track`` for M legs, their
durations and their sampling."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .path import (
    CONSTANT_JERK,
    FLT_EPS,
    N_SEG,
    SEG_ACCEL_END,
    SEG_CONST,
    SEG_DECEL_END,
    SEG_SPEED_CHANGE_END,
    calculate_path,
    kinematic_limit,
)
from .table import _eval_coeffs, _javp, _p_only, _Table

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
