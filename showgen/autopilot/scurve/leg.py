"""One leg with its own clock (ArduPilot's ``SCurve`` object, scalar): fly-through and
speed changes (``set_speed_max``, ``advance_target_along_track``)."""

from __future__ import annotations

import bisect
import math

import numpy as np

from .legs import track_limits
from .path import (
    CONSTANT_JERK,
    FLT_EPS,
    N_SEG,
    SEG_ACCEL_END,
    SEG_ACCEL_MAX,
    SEG_CONST,
    SEG_DECEL_END,
    SEG_INIT,
    SEG_SPEED_CHANGE_END,
    PathTimes,
    calculate_path,
    kinematic_limit,
)
from .table import _eval_coeffs, _javp, _Table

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
