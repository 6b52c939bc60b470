"""Wind on a fake vehicle: a bounded, seeded gust acceleration and the position error the
position controller is left with, added on top of the flight model's position.

The gusts are a few sinusoids per axis (vertical at a third); the position loop is a
critically damped second order loop of natural frequency ``omega_rad_s``, whose steady
response to each sinusoid is exact and closed form, so the offset is a pure function of
time (the same at any clock speed) and bounded by max_accel / omega^2 on each axis.
"""

from __future__ import annotations

import math
import random

import numpy as np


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
