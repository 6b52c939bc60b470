"""How the report prints a number: one place, so the memo and its test agree.

Every number in the memo is a value of the summary dict passed through ``num``; the test
formats every numeric value of report.json the same ways and checks the memo uses no other.
"""

from __future__ import annotations

import math

# decimals the memo may print a value with; the test tries each
DECIMALS: tuple[int, ...] = (0, 1, 2, 3, 7)  # 7: latitude and longitude


def num(value: float | int | None, decimals: int = 1) -> str:
    """``value`` with ``decimals`` decimals (ints as they are); None and NaN as 'n/a'."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    v = float(value)
    if not math.isfinite(v):
        return "n/a"
    if decimals not in DECIMALS:
        raise ValueError(f"decimals must be one of {DECIMALS}")
    text = f"{v:.{decimals}f}"
    if text in ("-0", "-0.0", "-0.00", "-0.000"):
        text = text[1:]
    return text


def renderings(value: float | int) -> set[str]:
    """Every text ``num`` can make of ``value`` (what the memo test accepts)."""
    if isinstance(value, bool):
        return set()
    out = {num(value, d) for d in DECIMALS}
    if isinstance(value, int):
        out.add(str(value))
    return out
