"""Cost of the S-curve leg model per drone-second (showgen.autopilot.scurve / wpnav).

One run prints: building M legs, sampling them over 60 s at 2 Hz and 10 Hz, the inverse
solve (speed for a given duration), and the scalar fly-through stepper at 400 Hz, each as
total seconds and microseconds per drone-second of flight, with ratios. No asserts.

    python benchmarks/autopilot_scurve.py [--legs 16000] [--seconds 60]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from showgen.autopilot import scurve as sc
from showgen.autopilot import wpnav as wn


def _timed(fn, repeat: int = 3):
    best = float("inf")
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--legs", type=int, default=16000)
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    m, span = args.legs, args.seconds
    rng = np.random.default_rng(0)
    p = wn.WPNavParams()
    jerk, snap = wn.scurve_jerk_snap(p)
    origin = rng.uniform(-50, 50, (m, 3))
    dest = origin + rng.uniform(-40, 40, (m, 3))
    speed = rng.uniform(1.0, 8.0, m)
    drone_s = m * span

    t_build, legs = _timed(
        lambda: sc.build_tracks(
            origin,
            dest,
            speed,
            p.speed_up_ms,
            p.speed_down_ms,
            p.accel_xy_mss,
            p.accel_z_mss,
            jerk,
            snap,
        )
    )
    print(
        f"legs {m}, window {span:.0f} s, {drone_s:.0f} drone-s; durations {np.median(legs.duration_s):.1f} s median"
    )
    print(f"build_tracks          {t_build * 1e3:9.1f} ms   {t_build / m * 1e6:8.2f} us/leg")
    rows = {}
    for hz in (2.0, 10.0):
        t = np.arange(0.0, span, 1.0 / hz)
        el, _ = _timed(lambda t=t: legs.sample(t[None, :]), repeat=2)
        rows[hz] = el
        print(
            f"sample {hz:4.0f} Hz ({t.size:4d} t) {el * 1e3:9.1f} ms   {el / drone_s * 1e6:8.3f} us/drone-s"
            f"   {el / (m * t.size) * 1e9:6.1f} ns/sample"
        )
    print(f"ratio 10 Hz / 2 Hz    {rows[10.0] / rows[2.0]:9.2f}   (samples x5)")

    lengths = np.linalg.norm(dest - origin, axis=1)
    durations = sc.leg_duration(lengths, speed, legs.accel_mss, jerk, snap) * rng.uniform(
        0.9, 1.5, m
    )
    el_inv, sol = _timed(
        lambda: sc.speed_for_duration(lengths, durations, legs.accel_mss, jerk, snap), repeat=1
    )
    el_dur, _ = _timed(lambda: sc.leg_duration(lengths, speed, legs.accel_mss, jerk, snap))
    print(
        f"speed_for_duration    {el_inv * 1e3:9.1f} ms   {el_inv / m * 1e6:8.2f} us/leg"
        f"   ({sol.feasible.mean() * 100:.0f} % feasible; {el_inv / el_dur:.0f}x one leg_duration)"
    )
    print(f"ratio inverse / sample at 2 Hz   {el_inv / rows[2.0]:6.2f}")

    pts = np.cumsum(rng.uniform(-15, 15, (9, 3)) * [1, 1, 0.2], axis=0)
    el_fly, r = _timed(lambda: wn.fly_legs(pts, p, leg_speeds_ms=(5.0, 2.5, 1.5)), repeat=1)
    flown = float(r.t_s[-1])
    print(
        f"fly_legs 400 Hz (1 drone, 8 legs, {flown:.1f} s)  {el_fly * 1e3:8.1f} ms"
        f"   {el_fly / flown * 1e6:8.1f} us/drone-s"
    )
    print(
        f"ratio fly_legs / vector sample at 10 Hz per drone-s   {(el_fly / flown) / (rows[10.0] / drone_s):8.0f}"
    )


if __name__ == "__main__":
    main()
