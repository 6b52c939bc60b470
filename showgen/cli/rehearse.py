"""``showgen rehearse SHOW``: fly a show (show.yaml or a built folder) on the fake fleet."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from .build import STAGES
from .common import kept
from .console import Console


def add_parser(sub: Any) -> argparse.ArgumentParser:
    r = sub.add_parser("rehearse", help="fly the show on a fake fleet on loopback")
    r.add_argument("show", help="show.yaml or a built missions/<show> folder")
    r.add_argument("--speed", type=float, default=None, help="clock multiple of real time")
    r.add_argument("--loss", type=float, default=0.0, help="packet loss fraction, 0..1")
    r.add_argument("--kill", type=int, default=0, help="drones that stop answering mid-show")
    r.add_argument("--wind", action="store_true", help="fake vehicles feel bounded wind")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", help="where rehearsal.json goes (default: the missions folder)")
    r.set_defaults(func=run)
    return r


def run(args: argparse.Namespace) -> int:
    """``showgen rehearse SHOW [--speed N] [--loss F] [--kill K] [--wind] [--seed S] [--out D]``."""
    from ..fsio import check_output_folder
    from ..rehearse import RehearsalOptions, rehearse, summary_text

    if args.out is not None:
        check_output_folder(Path(args.out), "--out folder")
    opts = RehearsalOptions(
        speed=args.speed,
        loss=float(args.loss),
        kill=int(args.kill),
        wind=bool(args.wind),
        seed=int(args.seed),
        out=None if args.out is None else Path(args.out),
        quiet=bool(getattr(args, "quiet", False)),
        allow_past_start=bool(getattr(args, "allow_past_start", False)),
        on_kept=kept,
        listener=Console(total=STAGES),  # a show.yaml is built as `showgen build` builds
    )
    report, code = rehearse(args.show, opts)
    print(summary_text(report, Path(report["written_to"])))
    return code
