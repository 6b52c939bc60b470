"""A move on the show's time line."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .legs import (
    MoveLegs,
)
from .vertical import (
    VerticalMove,
)


@dataclass(frozen=True)
class ScheduledMove:
    """A move on the show's time line: it starts at ``t_start_s`` (a whole second after
    liftoff, where its absolute NAV_DELAY ends); ``colors`` (N, 3) uint8 the drones show on
    arrival; ``display`` the display it reaches (None: the takeoff, the landing approach,
    the landing)."""

    name: str
    kind: str  # "takeoff" | "transition" | "landing"
    t_start_s: float
    legs: MoveLegs | VerticalMove
    colors: np.ndarray
    display: str | None = None

    @property
    def display_at_s(self) -> float:
        """When the display is formed: the slowest autopilot of the spread has arrived (a
        multi-leg move's relative NAV_DELAYs carry a slower autopilot's lateness from leg to
        leg, so its nominal arrival would not be a time every drone keeps)."""
        return self.t_start_s + self.legs.worst_duration_s
