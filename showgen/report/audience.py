"""Where the audience stands and what it faces: the axes of its view and its camera.

Shared by the figures (the audience's frame, its place on the air-space map) and the
animation (the show as it sees it). Metres in the show frame (east, north, up).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..formation import audience_axes as formation_axes
from ..model import DisplayFormation

EYE_HEIGHT_M = 1.7


def audience_axes(heading_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(across, forward) unit vectors in (east, north) for an audience facing ``heading_deg``:
    the displays' own axes (``formation.audience_axes``), horizontal. ``forward`` points
    from the audience towards the show; ``across`` is their right hand."""
    forward, right = formation_axes(heading_deg)
    return right[:2], forward[:2]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera in the show frame (metres)."""

    position: np.ndarray  # (3,)
    forward: np.ndarray  # (3,) unit, the optical axis
    right: np.ndarray  # (3,) unit
    up: np.ndarray  # (3,) unit
    distance_m: float  # horizontal distance to the middle of the displays
    pitch_deg: float

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, 3) points -> ((M, 2) image-plane coordinates, (M,) in front of the camera)."""
        q = points - self.position
        depth = q @ self.forward
        front = depth > 0.5
        safe = np.where(front, depth, 1.0)
        xy = np.stack([(q @ self.right) / safe, (q @ self.up) / safe], axis=-1)
        return xy, front


def audience_camera(displays: Sequence[DisplayFormation], heading_deg: float) -> Camera:
    """Where the audience stands: the display's distance in front of the show, facing it."""
    lit = [np.asarray(d.formation.positions)[np.asarray(d.formation.lit, bool)] for d in displays]
    pts = np.concatenate([p for p in lit if len(p)] or [np.zeros((1, 3))])
    centre = pts.mean(axis=0)
    distances = [d.distance_m for d in displays if d.distance_m is not None]
    if distances:
        dist = float(max(distances))
    else:  # horizontal displays only: stand as far off as they are high
        dist = float(max([d.altitude_m or 0.0 for d in displays] + [50.0]))
    across, fwd = audience_axes(heading_deg)
    position = np.array([centre[0] - fwd[0] * dist, centre[1] - fwd[1] * dist, EYE_HEIGHT_M])
    # depth of the show along the heading, so the camera is in front of all of it
    depth = (pts[:, :2] - position[:2]) @ fwd
    if depth.min() < 0.25 * dist:
        position[:2] -= fwd * (0.25 * dist - depth.min())
        dist = float((centre[:2] - position[:2]) @ fwd)
    pitch = math.atan2(centre[2] - EYE_HEIGHT_M, dist)
    f = np.array([fwd[0] * math.cos(pitch), fwd[1] * math.cos(pitch), math.sin(pitch)])
    r = np.array([across[0], across[1], 0.0])
    u = np.cross(r, f)
    return Camera(position, f, r, u, dist, math.degrees(pitch))
