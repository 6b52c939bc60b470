"""``showgen validate show.yaml [--wind]``: plan and check the show; write nothing."""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import ShowgenError
from ..pipeline import build_show
from .common import EXIT_ERROR, EXIT_OK, load_checked_show
from .console import Console


def add_parser(sub: Any) -> argparse.ArgumentParser:
    v = sub.add_parser("validate", help="plan and check the show; write nothing")
    v.add_argument("show")
    v.add_argument("--wind", action="store_true", help="replay with bounded random wind")
    v.add_argument("--runs", type=int, default=None, help="wind replays (default: show.yaml)")
    v.add_argument("--quiet", action="store_true")
    v.set_defaults(func=run)
    return v


def run(args: argparse.Namespace) -> int:
    """``showgen validate``: build the show in memory (nothing written) and print the flown
    checks, the parameter spread's failures or its least separation, and the wind's figures;
    EXIT_OK when the show holds, EXIT_ERROR otherwise."""
    from .. import validate, wind

    args.check_output = False  # validate writes nothing
    show = load_checked_show(args)
    if args.runs is not None and not 1 <= args.runs <= 1000:
        raise ShowgenError(f"--runs {args.runs}: give 1..1000 wind replays")
    console = Console(total=5, quiet=args.quiet)  # the wind shares the spread's stage
    built = build_show(show, console, wind=args.wind, wind_runs=args.runs)
    print(validate.summary_text(built.flown_check, show.limits))
    for line in built.spread_failures:
        print(f"FAIL {line}")
    if not built.spread_failures and built.spread:
        worst = min(built.spread, key=lambda c: c.min_separation_m)
        print(
            f"parameter spread: {len(built.spread)} autopilots hold the show (least "
            f"separation {worst.min_separation_m:.2f} m, {worst.corner})"
        )
    if built.wind is not None:
        print(wind.summary_text(built.wind))
    return EXIT_OK if built.ok else EXIT_ERROR
