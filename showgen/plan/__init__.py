"""Paths for one transition: straight lines, or the improved artificial potential field.

The improved APF (the source model, section 4), per drone i at q with goal g,
d_i = |g - q|, and every other drone j at distance rho_ij < R:

- attraction ``F_att = k_a (g - q)`` for d_i <= d*_goal, else ``k_a d*_goal (g - q)/d_i``
  (the magnitude is capped at k_a d*_goal);
- repulsion, scaled by d_i^n so that it vanishes at the goal (no unreachable goals):
  ``F_rep1 = k_r (1/rho - 1/R) (1/rho^2) d_i^n`` along the unit vector from j to i, and
  ``F_rep2 = (n/2) k_r (1/rho - 1/R)^2 d_i^(n-1)`` along the unit vector from i to its goal;
- step ``q(t+1) = q(t) + l F/|F|``, never longer than the remaining distance d_i;
- a random kick of ``perturbation_m`` when a drone is stuck (|F| vanishes, or no progress).

Neighbours inside R come from a KD-tree (scipy.spatial.cKDTree.query_pairs): one step is
O(N log N + pairs), never O(N^2). ``apf_step_reference`` is the direct O(N^2) transcription
the tests hold the vectorised version against.

The paper's step schedule (l = 0.5 m, times 0.99 every iteration) bounds a whole path by
0.5 / (1 - 0.99) = 50 m, so goals farther away are never reached. ``plan_apf`` keeps the
forces and fixes the schedule (``apf.schedule = "fixed"``): a constant step l until the drone
is within d*_goal of its goal, then l·decay^k (k = iterations spent inside), never below
``min_step_m``; an iteration cap that follows from the longest distance and the step. The
paper's own schedule stays available (``apf.schedule = "paper"``) to show the difference.

The paper's step moves every drone a full l whatever its neighbours do, so in a dense
formation (slots 2.13 m apart, inside R = 3 m) it brings pairs well under the minimum
separation (measured on the default show: 0.88-1.03 m). ``plan_apf`` therefore limits each
step (``keep_apart``, distance ``apf.keep_apart_m``, default 1.2 x the minimum separation,
0 = the paper's step alone): a drone's approach toward a neighbour is held within its share
of the gap above that distance, first by sliding (removing only the approach), then by
shortening, so no pair closes below it at any iteration. A drone blocked for good (entering
a formation between parked slots) takes a detour: a sub-goal beside its goal off the
formation's plane, then in square to the plane. The forces are the paper's throughout;
``apf_step`` is the paper's step, unlimited.

``forces``: the forces and one step (``apf_step``), vectorised over a KD-tree's pairs;
``limiter``: ``keep_apart``; ``reference``: the O(N^2) transcription; ``straight``:
straight lines; ``apf``: ``plan_apf``, a whole transition, and its thinned paths.
"""

from __future__ import annotations

from .apf import ApfPaths, plan_apf, thin_shared
from .forces import apf_forces, apf_step, neighbour_pairs
from .limiter import keep_apart
from .reference import apf_force_parts_reference, apf_forces_reference, apf_step_reference
from .straight import straight_paths

__all__ = [
    "ApfPaths",
    "apf_force_parts_reference",
    "apf_forces",
    "apf_forces_reference",
    "apf_step",
    "apf_step_reference",
    "keep_apart",
    "neighbour_pairs",
    "plan_apf",
    "straight_paths",
    "thin_shared",
]
