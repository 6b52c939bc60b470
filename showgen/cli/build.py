"""``showgen build show.yaml``: plan, validate and write missions/<show>/."""

from __future__ import annotations

import argparse
from typing import Any

from ..pipeline import build_show, publish_show
from .common import EXIT_OK, kept, load_checked_show
from .console import Console

#: Stages a build times: formations, choreography, validation, missions, parameter spread
#: and wind sensitivity (side by side), export, report.
STAGES = 7


def add_parser(sub: Any) -> argparse.ArgumentParser:
    b = sub.add_parser("build", help="plan, validate and write missions/<show>/")
    b.add_argument("show", help="the show.yaml")
    b.add_argument(
        "--force",
        action="store_true",
        help="write missions even if validation fails or the show outlasts the batteries",
    )
    b.add_argument("--no-report", action="store_true", help="skip figures, animation and memo")
    b.add_argument("--quiet", action="store_true", help="no per-stage progress lines")
    b.set_defaults(func=run)
    return b


def run(args: argparse.Namespace) -> int:
    from .. import report
    from ..fsio import LAST_PUBLISH

    show = load_checked_show(args)
    console = Console(total=STAGES, quiet=args.quiet)
    built = build_show(show, console, force=args.force, refuse_unsafe=True)
    for line in built.notes:
        console.say(f"showgen build: {line}")
    summary = publish_show(show, built, console, report=not args.no_report, on_kept=kept)
    if LAST_PUBLISH["method"] != "exchange":
        console.say(f"showgen build: {LAST_PUBLISH['method']}")
    console.result(report.one_line(summary, show.output))
    return EXIT_OK
