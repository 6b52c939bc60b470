"""The parameter spread's verdict: which corner of the spread breaks the show, and why."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: A display may be reached at most this late by any autopilot of the spread (s).
DISPLAY_LATE_MAX_S = 0.5


def spread_failures(show: Any, spread: Sequence[Any]) -> list[str]:
    """One line per corner of the parameter spread that breaks the show: separation under
    the limit, an absolute NAV_DELAY reached late (it would wait a day), a display reached
    more than DISPLAY_LATE_MAX_S late."""
    out = []
    limit = show.limits.min_separation_m
    for c in spread:
        why = []
        if c.min_separation_m < limit:
            a, b, t = c.min_separation_at
            why.append(
                f"drones {a + 1} and {b + 1} come {c.min_separation_m:.2f} m apart at "
                f"t = {t:.1f} s (limit {limit:g} m)"
            )
        if c.delays_missed:
            why.append(f"{c.delays_missed} absolute NAV_DELAYs reached after their second")
        if c.display_late_s > DISPLAY_LATE_MAX_S:
            why.append(f"a display reached {c.display_late_s:.2f} s late")
        if why:
            out.append(f"autopilot {c.corner}: " + "; ".join(why))
    return out
