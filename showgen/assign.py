"""Who goes where: exact assignment between two point sets (placeholder, being replaced).

``assign(start, goal, objective)`` is the stage's contract; the solver inside will change.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist


@dataclass(frozen=True)
class Assignment:
    assignment: np.ndarray  # (N,) int: start i goes to goal assignment[i]
    objective: str
    cost: float  # the objective's value at the optimum
    longest_m: float  # the longest straight flight
    solve_s: float
    method: str
    certificate: dict = field(default_factory=dict)


def assign(start: np.ndarray, goal: np.ndarray, objective: str = "squared") -> Assignment:
    t0 = time.perf_counter()
    d = cdist(start, goal)
    c = d * d if objective == "squared" else d
    rows, cols = linear_sum_assignment(c)
    a = np.empty(len(start), dtype=np.int64)
    a[rows] = cols
    lengths = d[np.arange(len(start)), a]
    return Assignment(
        assignment=a,
        objective=objective,
        cost=float(c[np.arange(len(start)), a].sum()),
        longest_m=float(lengths.max(initial=0.0)),
        solve_s=time.perf_counter() - t0,
        method="dense-scipy",
    )
