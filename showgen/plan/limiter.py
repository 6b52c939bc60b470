"""The step limiter: no pair of drones closes below a distance in one step."""

from __future__ import annotations

import numpy as np

# Rounding slack of the step limiter (metres): without it a drone held at exactly the
# limiter distance by two neighbours stops dead on a 1e-17 residual.
_APART_SLACK_M = 1e-9


def keep_apart(
    q: np.ndarray,
    delta: np.ndarray,
    distance_m: float,
    i: np.ndarray,
    j: np.ndarray,
    rho: np.ndarray,
    frozen: np.ndarray | None = None,
    *,
    slide_passes: int = 8,
) -> np.ndarray:
    """Limit each drone's displacement ``delta`` (N, 3) so no pair ends closer than
    ``distance_m`` (or closer than it was, if it already was).

    For each pair (i, j, rho) from a neighbour search, a drone's approach toward the other
    (its displacement projected on the line between them) is held within its share of
    ``rho - distance_m``: half when both move, all of it when the other is ``frozen``. The
    pair's projection then stays >= distance_m, and so does its distance.
    First ``slide_passes`` rounds remove only the excess approach (the drone slides
    around the other instead of stopping: a blocked drone finds its way round, out of the
    display plane if need be); then every step still over its share is shortened, which
    makes the guarantee exact whatever the slide left.
    """
    n_drones = len(q)
    frozen = np.zeros(n_drones, dtype=bool) if frozen is None else frozen
    if len(i) == 0:
        return delta
    u = (q[j] - q[i]) / np.maximum(rho, 1e-12)[:, None]  # from i toward j
    budget = np.maximum(rho - distance_m, 0.0)
    both = ~frozen[i] & ~frozen[j]
    share = np.where(both, 0.5, 1.0) * budget
    length0 = np.linalg.norm(delta, axis=1)
    delta = delta.copy()
    for _ in range(slide_passes):
        fix = np.zeros((n_drones, 3))
        any_over = False
        for me, sign in ((i, 1.0), (j, -1.0)):
            approach = sign * np.einsum("pk,pk->p", delta[me], u)
            excess = np.where(approach > share + _APART_SLACK_M, approach - share, 0.0)
            if excess.any():
                any_over = True
                for axis in range(3):
                    fix[:, axis] -= np.bincount(me, sign * excess * u[:, axis], n_drones)
        if not any_over:
            return delta
        delta += np.where(frozen[:, None], 0.0, fix)
    if slide_passes:
        # Constraints at wide angles (a drone wedged between two neighbours) make the
        # rounds above converge slowly: for the drones still over, remove exactly the
        # span of their violated directions, keeping the motion free of all of them.
        sides = []
        for me, sign in ((i, 1.0), (j, -1.0)):
            approach = sign * np.einsum("pk,pk->p", delta[me], u)
            over = approach > share + _APART_SLACK_M
            sides.append((me[over], sign * u[over]))
        me_all = np.concatenate([m for m, _ in sides])
        dirs = np.concatenate([d for _, d in sides])
        for drone in np.unique(me_all):
            rows = dirs[me_all == drone]  # (m, 3)
            delta[drone] -= rows.T @ (np.linalg.pinv(rows @ rows.T) @ (rows @ delta[drone]))
    # Never longer than asked (summed corrections could lengthen a step); shortening
    # keeps every approach within its share.
    length = np.linalg.norm(delta, axis=1)
    scale = np.minimum(1.0, length0 / np.maximum(length, 1e-300))
    delta *= scale[:, None]
    scale = np.ones(n_drones)
    for me, sign in ((i, 1.0), (j, -1.0)):
        approach = sign * np.einsum("pk,pk->p", delta[me], u)
        over = approach > share + _APART_SLACK_M
        if over.any():
            np.minimum.at(scale, me[over], share[over] / approach[over])
    return delta * scale[:, None]
