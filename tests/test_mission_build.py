"""build_missions / reconstruct_trajectories on small hand-made choreographies."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from showgen.config import load_show
from showgen.errors import ShowgenError
from showgen.mission import build_missions, fly_mission, reconstruct_trajectories
from showgen.mission import items as mi
from showgen.model import Choreography, Segment, Trajectories, Transition

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_S = 0.5


def _trapezoid(n: int, dt: float, accel_frac: float = 0.25) -> np.ndarray:
    """Shared progress s in [0, 1] over n intervals of dt: ramps of accel_frac of the time."""
    T = n * dt
    tr = accel_frac * T
    t = np.linspace(0.0, T, n + 1)
    v = 1.0 / (T - tr)  # cruise rate so that the area is 1
    a = v / tr
    s = np.where(t < tr, 0.5 * a * t**2, np.where(t <= T - tr, 0.5 * a * tr**2 + v * (t - tr),
                 1.0 - 0.5 * a * (T - t) ** 2))
    return np.clip(s, 0.0, 1.0)


def make_show(dialect: str = "ardupilot", **mission):
    show = load_show(ROOT / "show.yaml")
    return dataclasses.replace(
        show, mission=dataclasses.replace(show.mission, dialect=dialect, **mission)
    )


def make_choreography(curved: bool = True, hold_s: float = 3.0, n_side: int = 2) -> Choreography:
    """n_side² drones: layered takeoff, a straight transition, a curved (APF-like) one, landing."""
    sp = 3.0
    g = np.array([(c * sp, r * sp, 0.0) for r in range(n_side) for c in range(n_side)])
    n = len(g)
    layer = np.array([5.0 if (k % 2 == 0) else 7.0 for k in range(n)])
    f1 = np.array([(-4.0 + 3.0 * k, 12.0, 20.0 + 2.0 * (k % 3)) for k in range(n)])
    f2 = np.array([(-4.0 + 3.0 * k, 14.0, 34.0 - 2.5 * (k % 2)) for k in range(n)])
    f2 = f2[::-1].copy()
    ts: list[np.ndarray] = []
    ps: list[np.ndarray] = []
    segs: list[Segment] = []
    trans: list[Transition] = []
    state = {"t": 0.0, "k": 0, "p": g.copy()}

    def add(kind: str, name: str, duration: float, path_fn) -> None:
        steps = int(round(duration / SAMPLE_S))
        tt = state["t"] + SAMPLE_S * np.arange(steps + 1)
        pp = np.stack([path_fn(j / steps if steps else 1.0, j, steps) for j in range(steps + 1)], 1)
        k0 = state["k"]
        if ts:
            tt, pp = tt[1:], pp[:, 1:]
        ts.append(tt)
        ps.append(pp)
        k1 = k0 + steps
        segs.append(Segment(name, kind, state["t"], state["t"] + duration, k0, k1))
        state["t"] += duration
        state["k"] = k1
        state["p"] = pp[:, -1].copy()

    def move(a: np.ndarray, b: np.ndarray, steps_total: int, bulge: np.ndarray | None = None):
        s = _trapezoid(steps_total, SAMPLE_S)

        def fn(_f, j, _n):
            q = a + (b - a) * s[j]
            if bulge is not None:
                q = q + bulge * math.sin(math.pi * s[j])
            return q

        return fn

    def hold(duration: float, name: str) -> None:
        p = state["p"].copy()
        add("hold", name, duration, lambda _f, _j, _n: p)

    top = g.copy()
    top[:, 2] = layer
    add("takeoff", "takeoff", 12.0, move(g, top, 24))
    hold(4.0, "ground-hold")
    trans.append(Transition("t1", "launch", "f1", np.arange(n), "straight", "squared",
                            0.0, 0.0, 0.0, state["t"], 30.0))
    add("transition", "t1", 30.0, move(top, f1, 60))
    hold(hold_s, "f1")
    bulge = np.array([0.0, 3.0, 0.0]) if curved else None
    trans.append(Transition("t2", "f1", "f2", np.arange(n), "apf" if curved else "straight",
                            "squared", 0.0, 0.0, 0.0, state["t"], 30.0))
    add("transition", "t2", 30.0, move(f1, f2, 60, bulge))
    hold(hold_s, "f2")
    above = g.copy()
    above[:, 2] = 5.0
    t_land = state["t"]
    k_land = state["k"]
    add("transition", "to-landing", 30.0, move(f2, above, 60))
    add("landing", "landing", 12.0, move(above, g, 24))
    # the landing stretch is one segment in the choreography's terms
    segs = segs[:-2] + [Segment("landing", "landing", t_land, state["t"], k_land, state["k"])]
    t = np.concatenate(ts)
    pos = np.concatenate(ps, axis=1)
    colors = np.zeros((n, len(t), 3), dtype=np.uint8)
    k_f1 = segs[2].k_end
    colors[:, k_f1:, 0] = 255
    colors[:, segs[4].k_end :, 1] = 200
    return Choreography(
        launch_positions=g, landing_positions=g.copy(), transitions=tuple(trans),
        trajectories=Trajectories(t=t, positions=pos, colors=colors, segments=tuple(segs)),
    )
