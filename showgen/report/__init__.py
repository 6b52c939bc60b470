"""showgen report: the figures, the animation and the memo an organiser decides on.

- ``summarize(...) -> dict``: report.json (pure; see ``summary``).
- ``write_report(folder, show, displays, choreo, summary)``: figures, animation, memo.md and a
  self-contained memo.html into ``folder`` (the exporter; every file written atomically).
- ``one_line(summary, output) -> str``: the line ``showgen build`` ends with.
- ``run_report_cli(args) -> int``: ``showgen report show.yaml``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import ShowgenError
from ..fsio import atomic_write_bytes, atomic_write_text
from ..model import Choreography, DisplayFormation
from ._format import num
from .summary import REPORT_VERSION, recommend, summarize

__all__ = [
    "REPORT_VERSION",
    "summarize",
    "recommend",
    "write_report",
    "one_line",
    "run_report_cli",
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


def run_report_cli(args: Any) -> int:
    """``showgen report show.yaml``: re-plan the show and rewrite the report of its build.

    The figures need the formations and trajectories, which a built folder does not keep, so
    the pure stages run again (they are deterministic and seeded). The build must exist and
    come from the same show.yaml; report/ and report.json are replaced whole.
    """
    from ..config import load_show
    from ..fsio import atomic_write_json, staged_folder
    from ..pipeline import Progress, fly_show, plan_show  # the same stage runner as build
    from .summary import config_sha256

    show = load_show(args.show)
    built = show.output / "report.json"
    if not (show.output / "manifest.json").exists() or not built.exists():
        raise ShowgenError(
            f"no built show in {show.output}; run `showgen build {args.show}` first "
            "(it writes the report too)"
        )
    try:
        old = json.loads(built.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ShowgenError(
            f"{built} cannot be read ({exc}); rebuild with `showgen build`"
        ) from None
    if old.get("version") != REPORT_VERSION:
        raise ShowgenError(
            f"{built} has version {old.get('version')!r}, this showgen writes {REPORT_VERSION}; "
            f"rebuild with `showgen build {args.show}`"
        )
    if old.get("config_sha256") != config_sha256(show.raw):
        raise ShowgenError(
            f"{args.show} changed since {show.output} was built; run `showgen build {args.show}` "
            "so that the missions and the report agree"
        )
    progress = Progress(total=6, quiet=getattr(args, "quiet", False))
    # the build already weighed the batteries (--force or not); the memo says what follows
    planned = plan_show(show, progress, force=True)
    choreo = planned["choreography"]
    flight = fly_show(show, choreo, progress)
    missions, check_flown, wind = flight["missions"], flight["validation"], flight["wind"]
    summary = summarize(
        show,
        planned["displays"],
        choreo,
        planned["validation"],
        check_flown,
        missions,
        wind,
        progress.timings,
        spread=flight["spread"],
    )
    with progress.stage("report"), staged_folder(show.output / "report") as stage:
        write_report(stage, show, planned["displays"], choreo, summary)
    from ..rehearse.run import settings_for_report

    summary["rehearsal"] = settings_for_report(show)  # as the build keeps it
    atomic_write_json(built, summary)
    print(one_line(summary, show.output))
    return 0
