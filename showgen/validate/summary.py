"""The validation in words: one line, or a short summary for ``showgen validate``."""

from __future__ import annotations

import math

from ..config import Limits
from ..model import ValidationResult


def describe(result: ValidationResult) -> str:
    """One line: the worst violation (drones, time, value) and how many more; or that it is safe."""
    if result.ok:
        a, b, t = result.min_separation_at
        if math.isfinite(result.min_separation_m):
            return (
                f"safe: closest approach {result.min_separation_m:.2f} m "
                f"(drones {a + 1} and {b + 1} at t = {t:.2f} s)"
            )
        return "safe: no two drones come near each other"
    worst = result.violations[0]
    more = len(result.violations) - 1
    tail = f", and {more} more violation{'s' if more != 1 else ''}" if more else ""
    return f"unsafe: {worst.message}{tail}"


def summary_text(result: ValidationResult, limits: Limits) -> str:
    """A short multi-line summary for ``showgen validate``."""
    a, b, t = result.min_separation_at
    sep = (
        f"{result.min_separation_m:.2f} m (drones {a + 1} and {b + 1} at t = {t:.2f} s)"
        if math.isfinite(result.min_separation_m)
        else "no pair within reach"
    )
    lines = [
        f"min separation  {sep}; limit {limits.min_separation_m:g} m",
        f"max speed       {result.max_speed_h_ms:.2f} m/s horizontal (limit "
        f"{limits.max_speed_h_ms:g}), {result.max_speed_v_ms:.2f} m/s vertical (limit "
        f"{limits.max_speed_v_ms:g})",
        f"max accel       {result.max_accel_ms2:.2f} m/s² (limit {limits.max_accel_ms2:g})",
        f"max altitude    {result.max_altitude_m:.2f} m (ceiling {limits.max_altitude_m:g} m)",
    ]
    if result.ok:
        lines.append("result          SAFE: no violations")
    else:
        kinds: dict[str, int] = {}
        for v in result.violations:
            kinds[v.kind] = kinds.get(v.kind, 0) + 1
        counts = ", ".join(f"{c} {k}" for k, c in kinds.items())
        lines.append(f"result          UNSAFE: {len(result.violations)} violations ({counts})")
        for v in result.violations[:5]:
            lines.append(f"  - {v.message}")
        if len(result.violations) > 5:
            lines.append(f"  ... and {len(result.violations) - 5} more")
    return "\n".join(lines)
