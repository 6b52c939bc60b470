"""Closed-form, acceleration-limited motion in the vehicle's local ENU frame (metres, seconds).

A leg is a straight line flown with a trapezoidal speed profile: from the speed it starts
with, accelerate at ``a`` up to ``v_max``, cruise, and decelerate to the end speed (0 for a
waypoint the vehicle stops at). Along a sloped line the limits are the tighter of the
horizontal ones (speed, acceleration) and the vertical ones (climb or descent rate,
vertical acceleration), as ArduPilot's WPNAV_SPEED / _SPEED_UP / _SPEED_DN / _ACCEL /
_ACCEL_Z bound a copter's waypoint navigation. A rest-to-rest leg of length L takes
L / v + v / a when L >= v^2 / a (else 2 sqrt(L / a)).

Every motion is a pure function of time, so telemetry at any instant and arrival times are
exact whatever the clock speed (no integration step).

Wind (optional, seeded) is a bounded horizontal/vertical acceleration made of a few
sinusoidal gusts; the position controller's response to it (a critically damped second
order loop) is added to the planned position, also in closed form.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Profile:
    """1-D speed profile over ``length_m``: phases of (duration_s, start speed, accel)."""

    length_m: float
    phases: tuple[tuple[float, float, float], ...]

    @property
    def duration_s(self) -> float:
        return sum(p[0] for p in self.phases)

    def at(self, t: float) -> tuple[float, float]:
        """(distance along, speed) at ``t`` seconds after the start."""
        s = 0.0
        for dur, v0, a in self.phases:
            if t <= dur:
                return min(self.length_m, s + v0 * t + 0.5 * a * t * t), max(0.0, v0 + a * t)
            s += v0 * dur + 0.5 * a * dur * dur
            t -= dur
        end_speed = 0.0
        if self.phases:
            dur, v0, a = self.phases[-1]
            end_speed = max(0.0, v0 + a * dur)
        return self.length_m, end_speed


def profile(length_m: float, v0: float, v_max: float, accel: float, v_end: float = 0.0) -> Profile:
    """Trapezoidal profile from speed ``v0`` to ``v_end`` over ``length_m`` (see module doc)."""
    L = max(0.0, float(length_m))
    a = max(1e-6, float(accel))
    vm = max(1e-6, float(v_max))
    v0 = max(0.0, float(v0))
    v1 = min(max(0.0, float(v_end)), vm)
    if L <= 1e-9:
        return Profile(0.0, ())
    # the end speed must be reachable from v0 over L
    v1 = min(v1, math.sqrt(v0 * v0 + 2 * a * L))
    if (v0 * v0 - v1 * v1) / (2 * a) >= L:
        # cannot slow down in time at the limit: brake harder, evenly
        ab = (v0 * v0 - v1 * v1) / (2 * L)
        return Profile(L, (((v0 - v1) / ab, v0, -ab),))
    phases: list[tuple[float, float, float]] = []
    if v0 > vm:
        d1 = (v0 * v0 - vm * vm) / (2 * a)
        d3 = (vm * vm - v1 * v1) / (2 * a)
        phases.append(((v0 - vm) / a, v0, -a))
        cruise = L - d1 - d3
        if cruise > 0:
            phases.append((cruise / vm, vm, 0.0))
        phases.append(((vm - v1) / a, vm, -a))
        return Profile(L, tuple(p for p in phases if p[0] > 0))
    d1 = (vm * vm - v0 * v0) / (2 * a)
    d3 = (vm * vm - v1 * v1) / (2 * a)
    if d1 + d3 <= L:
        vp = vm
        cruise = L - d1 - d3
    else:
        vp = math.sqrt((2 * a * L + v0 * v0 + v1 * v1) / 2)
        cruise = 0.0
    phases.append(((vp - v0) / a, v0, a))
    if cruise > 0:
        phases.append((cruise / vp, vp, 0.0))
    phases.append(((vp - v1) / a, vp, -a))
    return Profile(L, tuple(p for p in phases if p[0] > 1e-12))


@dataclass(frozen=True)
class Limits:
    """Speed and acceleration limits (m/s, m/s^2), ArduCopter WPNAV_* style."""

    speed_h: float = 10.0
    speed_up: float = 2.5
    speed_down: float = 1.5
    accel_h: float = 2.5
    accel_z: float = 1.0

    def along(self, direction: np.ndarray) -> tuple[float, float]:
        """(v_max, accel) along the unit vector ``direction``."""
        h = math.hypot(direction[0], direction[1])
        z = abs(direction[2])
        v, a = math.inf, math.inf
        if h > 1e-9:
            v, a = self.speed_h / h, self.accel_h / h
        if z > 1e-9:
            vz = self.speed_up if direction[2] > 0 else self.speed_down
            v, a = min(v, vz / z), min(a, self.accel_z / z)
        return v, a


class Motion:
    """A motion of the vehicle from ``t0_s`` on (simulated seconds)."""

    t0_s: float
    end_s: float

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) ENU at simulated time ``t``."""
        raise NotImplementedError


class Hold(Motion):
    """Stay at ``position``."""

    def __init__(self, position: np.ndarray, t0_s: float) -> None:
        self.position = np.asarray(position, dtype=float).copy()
        self.t0_s = t0_s
        self.end_s = t0_s

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.position.copy(), np.zeros(3)


class Leg(Motion):
    """A straight leg from ``start`` to ``end`` starting at ``t0_s`` with speed ``v0``."""

    def __init__(
        self,
        start: np.ndarray,
        end: np.ndarray,
        t0_s: float,
        limits: Limits,
        v0: float = 0.0,
        v_end: float = 0.0,
    ) -> None:
        self.start = np.asarray(start, dtype=float).copy()
        self.end = np.asarray(end, dtype=float).copy()
        delta = self.end - self.start
        length = float(np.linalg.norm(delta))
        self.direction = delta / length if length > 1e-9 else np.zeros(3)
        v_max, accel = limits.along(self.direction) if length > 1e-9 else (1.0, 1.0)
        self.v_max = v_max
        self.profile = profile(length, v0, v_max, accel, v_end)
        self.t0_s = t0_s
        self.end_s = t0_s + self.profile.duration_s

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s, v = self.profile.at(max(0.0, t - self.t0_s))
        return self.start + self.direction * s, self.direction * v


class Wind:
    """Bounded, seeded gust acceleration and the position error it causes.

    ``max_accel_ms2`` bounds the acceleration's magnitude on each axis (vertical at a third);
    the position loop has natural frequency ``omega_rad_s`` (critically damped), so the
    error on an axis is at most max_accel / omega^2.
    """

    def __init__(
        self, max_accel_ms2: float, seed: int = 0, omega_rad_s: float = 1.5, gusts: int = 3
    ) -> None:
        rng = random.Random(seed)
        self.max_accel_ms2 = max_accel_ms2
        self.omega = omega_rad_s
        self.terms: list[tuple[int, float, float, float]] = []  # axis, amp, w, phase
        for axis in range(3):
            scale = max_accel_ms2 * (1.0 / 3.0 if axis == 2 else 1.0)
            weights = [rng.random() + 0.2 for _ in range(gusts)]
            total = sum(weights)
            for wgt in weights:
                w = rng.uniform(0.05, 0.8)
                self.terms.append((axis, scale * wgt / total, w, rng.uniform(0, 2 * math.pi)))

    def acceleration(self, t: float) -> np.ndarray:
        out = np.zeros(3)
        for axis, amp, w, ph in self.terms:
            out[axis] += amp * math.sin(w * t + ph)
        return out

    def offset(self, t: float) -> np.ndarray:
        """Steady-state position error (m) of the critically damped loop at time ``t``."""
        out = np.zeros(3)
        wn = self.omega
        for axis, amp, w, ph in self.terms:
            # H(jw) = 1 / (wn^2 - w^2 + 2j wn w)
            re, im = wn * wn - w * w, 2 * wn * w
            mag = 1.0 / math.hypot(re, im)
            out[axis] += amp * mag * math.sin(w * t + ph - math.atan2(im, re))
        return out
