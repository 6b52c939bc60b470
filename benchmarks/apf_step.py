"""One improved-APF step: the KD-tree version against O(N^2) all-pairs, N = 900, 2,000, 5,000.

Drones sit on a jittered vertical lattice at the formation spacing (2.13 m, so every drone
has neighbours inside R = 3 m, as in a display) and fly to goals 100-300 m away. Timed from
one run each (best of a few for the fast versions), printed with ratios:

- ``kdtree``: showgen.plan.apf_step (cKDTree.query_pairs, bincount accumulation);
- ``dense``: the same forces from all N^2 pairs with numpy, chunked by rows;
- ``transcription``: showgen.plan.apf_step_reference, the paper's equations drone by drone
  and pair by pair in Python (what the tests hold the KD-tree version against).

Usage: python benchmarks/apf_step.py [--sizes 900 2000 5000] [--no-transcription]
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import time
from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from showgen.config import Apf
from showgen.plan import apf_step, apf_step_reference

APF = Apf(
    k_attract=3.0,
    d_goal_star_m=3.0,
    k_repulse=10.0,
    n=2.0,
    radius_m=3.0,
    step_m=0.5,
    decay=0.99,
    min_step_m=0.05,
    perturbation_m=0.1,
    converge_m=0.05,
    max_iterations=None,
    seed=0,
)


def display_case(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    i = np.arange(n)
    q = np.c_[(i % side) * 2.13, np.full(n, 270.0), 20.0 + (i // side) * 2.13]
    q += rng.normal(0.0, 0.2, q.shape)
    goals = q + rng.uniform(-1.0, 1.0, q.shape) * [150.0, 150.0, 60.0]
    return q, goals


def dense_step(q: np.ndarray, goals: np.ndarray, step_m: float, apf: Apf) -> np.ndarray:
    """The same step from all pairs (O(N^2) work and memory per row chunk), no kicks."""
    to_goal = goals - q
    d = np.linalg.norm(to_goal, axis=1)
    unit = np.divide(to_goal, d[:, None], out=np.zeros_like(to_goal), where=d[:, None] > 0)
    cap = np.where(d > apf.d_goal_star_m, apf.d_goal_star_m / np.maximum(d, 1e-300), 1.0)
    f = apf.k_attract * cap[:, None] * to_goal
    chunk = max(1, 4_000_000 // len(q))
    for a in range(0, len(q), chunk):
        diff = q[a : a + chunk, None, :] - q[None, :, :]  # (c, N, 3)
        rho = np.linalg.norm(diff, axis=2)
        inside = (rho < apf.radius_m) & (rho > 0)
        c = np.where(inside, 1.0 / np.where(inside, rho, 1.0) - 1.0 / apf.radius_m, 0.0)
        w1 = np.where(inside, c / np.where(inside, rho, 1.0) ** 3, 0.0)  # c / rho^2 / rho
        rep1 = (w1[:, :, None] * diff).sum(axis=1)
        c2 = (c * c).sum(axis=1)
        da = d[a : a + chunk]
        f[a : a + chunk] += apf.k_repulse * (da**apf.n)[:, None] * rep1
        f[a : a + chunk] += (0.5 * apf.n * apf.k_repulse * da ** (apf.n - 1) * c2)[:, None] * unit[
            a : a + chunk
        ]
    fn = np.linalg.norm(f, axis=1)
    step = np.minimum(step_m, d)
    return q + step[:, None] * np.divide(
        f, fn[:, None], out=np.zeros_like(f), where=fn[:, None] > 0
    )


def timed(fn: Callable[[np.random.Generator], np.ndarray], repeat: int) -> tuple[float, np.ndarray]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(np.random.default_rng(1))
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[900, 2000, 5000])
    ap.add_argument("--no-transcription", action="store_true", help="skip the Python O(N^2)")
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python "
        f"{platform.python_version()}, numpy {np.__version__}"
    )
    print(
        f"{'N':>6} {'pairs<R':>8} {'kdtree ms':>10} {'dense ms':>9} {'dense/kd':>9} "
        f"{'transcr. s':>11} {'transcr./kd':>12} {'max |diff| m':>13}"
    )
    for n in args.sizes:
        q, goals = display_case(n)
        t_kd, kd = timed(functools.partial(apf_step, q, goals, 0.5, APF), 5)
        t_dense, dense = timed(lambda _rng, q=q, goals=goals: dense_step(q, goals, 0.5, APF), 2)
        pairs = len(cKDTree(q).query_pairs(APF.radius_m))
        diff = float(np.abs(dense - kd).max())
        if args.no_transcription:
            t_ref_s, ratio = "-", "-"
        else:
            t_ref, ref = timed(functools.partial(apf_step_reference, q, goals, 0.5, APF), 1)
            diff = max(diff, float(np.abs(ref - kd).max()))
            t_ref_s, ratio = f"{t_ref:.2f}", f"{t_ref / t_kd:.0f}x"
        print(
            f"{n:>6} {pairs:>8} {t_kd * 1e3:>10.2f} {t_dense * 1e3:>9.1f} "
            f"{t_dense / t_kd:>8.1f}x {t_ref_s:>11} {ratio:>12} {diff:>13.2e}"
        )


if __name__ == "__main__":
    main()
