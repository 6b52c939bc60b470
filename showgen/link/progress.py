"""What the operator sees during and after an upload: a progress bar (or plain lines when
stderr is not a terminal), the result table and the JSON report."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from .upload import DroneResult

REPORT_VERSION = 1


class UploadProgress:
    """A one-line bar on a terminal; one plain line per finished drone otherwise."""

    def __init__(self, total: int, stream: TextIO | None = None, tty: bool | None = None) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.done = 0
        self.failed = 0
        self.items = 0
        self.t0 = time.monotonic()
        self._last_draw = 0.0

    def __call__(self, r: DroneResult) -> None:
        self.done += 1
        if r.verified:
            self.items += r.items
        else:
            self.failed += 1
        if self.tty:
            now = time.monotonic()
            if r.verified and self.done < self.total and now - self._last_draw < 0.1:
                return
            self._last_draw = now
            if not r.verified:
                self.stream.write("\r\x1b[K" + _result_line(r) + "\n")
            self._draw()
        else:
            self.stream.write(_result_line(r) + f"  [{self.done}/{self.total}]\n")
            self.stream.flush()

    def _draw(self) -> None:
        width = 30
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * width))
        bar = "#" * filled + "-" * (width - filled)
        dt = time.monotonic() - self.t0
        rate = self.items / dt if dt > 0 else 0.0
        self.stream.write(
            f"\r\x1b[Kupload [{bar}] {self.done}/{self.total} drones, "
            f"{self.failed} failed, {rate:,.0f} items/s, {dt:.1f} s"
        )
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


def _result_line(r: DroneResult) -> str:
    where = f"drone {r.drone_id} (network {r.network}, sysid {r.sysid})"
    if r.verified:
        return f"{where}: verified, {r.items} items in {r.time_s:.2f} s, {r.retries} retries"
    return f"{where}: FAILED: {r.reason}"


def format_table(results: list[DroneResult]) -> str:
    """drone | network | sysid | items | result | time | retries (| why, for failures)."""
    head = ("drone", "network", "sysid", "items", "result", "time_s", "retries", "reason")
    rows = [
        (
            str(r.drone_id),
            str(r.network),
            str(r.sysid),
            str(r.items) + (f"+{r.fence_items}f" if r.fence_items is not None else ""),
            r.result if r.verified else "FAILED",
            f"{r.time_s:.2f}",
            str(r.retries),
            r.reason,
        )
        for r in results
    ]
    widths = [
        max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(head)
    ]
    lines = []
    for row in [head, *rows]:
        cells = [
            c.rjust(w) if i in (0, 1, 2, 3, 5, 6) else c.ljust(w)
            for i, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines)


def summary_line(results: list[DroneResult], wall_s: float) -> str:
    ok = sum(r.verified for r in results)
    items = sum(r.items for r in results if r.verified)
    rate = items / wall_s if wall_s > 0 else 0.0
    text = f"{ok} of {len(results)} drones verified ({items} items, {wall_s:.1f} s, {rate:,.0f} items/s)"
    failed = [r for r in results if not r.verified]
    if failed:
        text += f"; {len(failed)} failed"
    return text


def report_dict(
    results: list[DroneResult],
    *,
    show: str,
    missions: str,
    fleet: str,
    started_utc: str,
    wall_s: float,
    signed: bool,
    fence: bool,
) -> dict[str, object]:
    """The JSON report (``--json``): the table, machine-readable, with a version."""
    return {
        "version": REPORT_VERSION,
        "kind": "showgen-upload",
        "show": show,
        "missions": missions,
        "fleet": fleet,
        "started_utc": started_utc,
        "wall_s": round(wall_s, 3),
        "signed": signed,
        "fence": fence,
        "drones_total": len(results),
        "verified": sum(r.verified for r in results),
        "failed": sum(not r.verified for r in results),
        "ok": all(r.verified for r in results),
        "drones": [r.as_dict() for r in results],
    }
