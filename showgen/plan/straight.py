"""Straight lines, and the start/goal check every planner makes."""

from __future__ import annotations

import numpy as np

from ..errors import ShowgenError


def as_points(name: str, a: np.ndarray) -> np.ndarray:
    """``a`` as an (N, 3) float array of finite metres, or ShowgenError naming it."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ShowgenError(f"{name} must be an (N, 3) array of metres, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ShowgenError(f"{name} holds NaN or infinite coordinates; fix the formation")
    return a


def straight_paths(start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Straight lines: each drone's start and goal.

    Parameters
    ----------
    start, goal : (n_drones, 3) float array, show-frame ENU metres

    Returns
    -------
    (n_drones, 2, 3) float array, show-frame ENU metres
        ``[:, 0]`` the start, ``[:, 1]`` the goal of each drone.
    """
    start = as_points("start", start)
    goal = as_points("goal", goal)
    return np.stack([start, goal], axis=1)
