"""The fleet's shared simulated clock: a start UTC and a speed multiple of real time.

Flight (kinematics, NAV_DELAY, battery, SYSTEM_TIME) runs on simulated time; the link
(heartbeats, mission-protocol timeouts, latency) runs on wall time, because the ground
station on the other end of the socket lives in wall time.
"""

from __future__ import annotations

import threading
import time
from datetime import UTC, datetime

_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)


def parse_utc(text: str) -> datetime:
    """An ISO 8601 UTC time ("2026-12-31T20:00:00Z") as an aware datetime."""
    value = datetime.fromisoformat(text.replace("Z", "+00:00"))
    if value.tzinfo is None:
        value = value.replace(tzinfo=UTC)
    return value.astimezone(UTC)


class SimClock:
    """Simulated UTC = ``start_utc`` + (wall seconds since the anchor) x ``speed``.

    ``now_s()`` is simulated seconds since ``start_utc`` (float); ``utc_s()`` is simulated
    seconds since the Unix epoch. ``set_speed`` and ``jump_to`` re-anchor without a jump
    backwards in simulated time unless asked.
    """

    def __init__(self, start_utc: datetime | str | None = None, speed: float = 1.0) -> None:
        if start_utc is None:
            start_utc = datetime.now(UTC)
        elif isinstance(start_utc, str):
            start_utc = parse_utc(start_utc)
        if speed <= 0:
            raise ValueError(f"clock speed must be > 0 (got {speed}); use 1 for real time")
        self.start_utc: datetime = start_utc.astimezone(UTC)
        self._start_epoch_s = (self.start_utc - _EPOCH).total_seconds()
        self._lock = threading.Lock()
        self._speed = float(speed)
        self._anchor_wall = time.monotonic()
        self._anchor_sim = 0.0

    @property
    def speed(self) -> float:
        return self._speed

    def now_s(self) -> float:
        """Simulated seconds since ``start_utc``."""
        with self._lock:
            return self._anchor_sim + (time.monotonic() - self._anchor_wall) * self._speed

    def utc_s(self) -> float:
        """Simulated Unix time, seconds."""
        return self._start_epoch_s + self.now_s()

    def utc(self) -> datetime:
        return datetime.fromtimestamp(self.utc_s(), UTC)

    def to_utc_s(self, sim_s: float) -> float:
        return self._start_epoch_s + sim_s

    def wall_delay_until(self, sim_s: float) -> float:
        """Wall seconds from now until simulated time ``sim_s`` (0 if it has passed)."""
        return max(0.0, (sim_s - self.now_s()) / self._speed)

    def set_speed(self, speed: float) -> None:
        if speed <= 0:
            raise ValueError(f"clock speed must be > 0 (got {speed})")
        with self._lock:
            wall = time.monotonic()
            self._anchor_sim += (wall - self._anchor_wall) * self._speed
            self._anchor_wall = wall
            self._speed = float(speed)

    def jump_to(self, sim_s: float) -> None:
        """Set simulated time to ``sim_s`` seconds after ``start_utc`` (for rehearsals)."""
        with self._lock:
            self._anchor_wall = time.monotonic()
            self._anchor_sim = float(sim_s)
