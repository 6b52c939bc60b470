"""showgen report: the figures, the animation and the memo an organiser decides on.

- ``summarize(...) -> dict``: report.json (pure; see ``summary``).
- ``write_report(folder, show, displays, choreo, summary)``: figures, animation, memo.md and a
  self-contained memo.html into ``folder`` (the exporter; every file written atomically).
- ``one_line(summary, output) -> str``: the line ``showgen build`` ends with.
- ``read_report(path) -> ReportFile``: report.json read back, its version checked (rehearse).

The command ``showgen report show.yaml`` is ``showgen.cli.report``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..fsio import atomic_write_bytes, atomic_write_text
from ..model import Choreography, DisplayFormation
from ._format import num
from .recommendation import recommend
from .report_file import REPORT_VERSION, ReportFile, read_report
from .summary import summarize

__all__ = [
    "REPORT_VERSION",
    "summarize",
    "recommend",
    "write_report",
    "one_line",
    "read_report",
    "ReportFile",
    "EMBED_LIMIT_BYTES",
]

# the animation is embedded in memo.html only below this size (a page should open quickly)
EMBED_LIMIT_BYTES = 12_000_000


def write_report(
    folder: Path,
    show: Any,
    displays: Sequence[DisplayFormation],
    choreo: Choreography,
    summary: Mapping[str, Any],
) -> None:
    """Write every figure, the animation and the memo (Markdown and HTML) into ``folder``."""
    from .animation import write_animation
    from .figures import all_figures
    from .memo import FigureRef, memo_blocks, to_html, to_markdown

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures = all_figures(show, displays, choreo, summary)
    files: dict[str, bytes] = {}
    refs: list[FigureRef] = []
    for f in figures:
        atomic_write_bytes(folder / f.name, f.png)
        files[f.name] = f.png
        refs.append(FigureRef(f.name, f.title, f.caption))
    if show.report.animation:
        for name in write_animation(
            folder,
            choreo.trajectories,
            displays,
            show.site.heading_deg,
            show.report.animation_fps,
            show.report.animation_seconds,
        ):
            if name.endswith(".gif"):
                data = (folder / name).read_bytes()
                if len(data) <= EMBED_LIMIT_BYTES:
                    files[name] = data
                refs.insert(
                    0,
                    FigureRef(
                        name,
                        "The show from the audience",
                        "The whole show, liftoff to landing, as the audience sees it: drones in "
                        "their colours on the night sky, dim grey where their lights are off.",
                    ),
                )
    blocks = memo_blocks(summary, refs)
    atomic_write_text(folder / "memo.md", to_markdown(blocks))
    atomic_write_text(folder / "memo.html", to_html(blocks, files, f"Show memo: {summary['show']}"))


def one_line(summary: Mapping[str, Any], output: Path) -> str:
    """What ``showgen build`` prints last: drones, duration, closest approach, verdict, folder."""
    s = summary
    verdict = {
        "hold": "recommendation: hold",
        "hold_if": "recommendation: hold only on conditions",
        "do_not_hold": "recommendation: do not hold",
    }[s["recommendation"]["verdict"]]
    return (
        f"{s['show']}: {s['drone_count']} drones, {num(s['duration_s'], 0)} s, "
        f"min separation {num(s['flown']['min_separation_m'], 2)} m as flown "
        f"(limit {num(s['limits']['min_separation_m'], 2)} m); {verdict}; missions in {output}"
    )
