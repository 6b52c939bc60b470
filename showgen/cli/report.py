"""``showgen report show.yaml``: re-plan the show and rewrite the report of its build."""

from __future__ import annotations

import argparse
import json
from typing import Any

from ..errors import ShowgenError
from ..pipeline import build_show, summary_of, timed_stage
from .common import EXIT_OK
from .console import Console

#: Stages the report command times: formations, choreography, validation, missions, the
#: parameter spread with the wind sensitivity, report.
STAGES = 6


def add_parser(sub: Any) -> argparse.ArgumentParser:
    rp = sub.add_parser("report", help="figures, animation and memo for a show")
    rp.add_argument("show", help="the show.yaml")
    rp.add_argument("--quiet", action="store_true")
    rp.set_defaults(func=run)
    return rp


def run(args: argparse.Namespace) -> int:
    """The figures need the formations and trajectories, which a built folder does not keep,
    so the pure stages run again (they are deterministic and seeded). The build must exist
    and come from the same show.yaml; report/ and report.json are replaced whole."""
    from .. import report
    from ..config import load_show
    from ..fsio import atomic_write_json, staged_folder
    from ..report.summary import config_sha256

    show = load_show(args.show)
    built_json = show.output / "report.json"
    if not (show.output / "manifest.json").exists() or not built_json.exists():
        raise ShowgenError(
            f"no built show in {show.output}; run `showgen build {args.show}` first "
            "(it writes the report too)"
        )
    try:
        old = json.loads(built_json.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ShowgenError(
            f"{built_json} cannot be read ({exc}); rebuild with `showgen build`"
        ) from None
    if old.get("version") != report.REPORT_VERSION:
        raise ShowgenError(
            f"{built_json} has version {old.get('version')!r}, this showgen writes "
            f"{report.REPORT_VERSION}; rebuild with `showgen build {args.show}`"
        )
    if old.get("config_sha256") != config_sha256(show.raw):
        raise ShowgenError(
            f"{args.show} changed since {show.output} was built; run `showgen build {args.show}` "
            "so that the missions and the report agree"
        )
    console = Console(total=STAGES, quiet=getattr(args, "quiet", False))
    # the build already weighed the batteries (--force or not); the memo says what follows
    built = build_show(show, console, force=True)
    summary = summary_of(show, built)
    with timed_stage("report", console), staged_folder(show.output / "report") as stage:
        report.write_report(stage, show, built.displays, built.choreography, summary)
    atomic_write_json(built_json, summary)
    console.result(report.one_line(summary, show.output))
    return EXIT_OK
