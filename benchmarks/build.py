"""The default show as an operator builds it: `showgen build --no-report`, then the report.

    python benchmarks/build.py [show.yaml] [--runs 1]

Runs the real CLI in a fresh process on a copy of the show (show.yaml and the pictures
beside it, in a temporary folder, so ``missions/`` is not touched): first
``showgen build --no-report show.yaml``, then ``showgen build show.yaml`` (the same build
and the report: figures, animation, memo). Prints for each run the wall seconds from
process start to exit (interpreter start and imports included), the CPU seconds of the
process and its forked workers, and each stage's seconds as the CLI itself reports them
('[k/8] <stage> done in <s> s'); then the report stage alone, against issue 17's goal
(the build under 15 s, under 10 s on an idle 2-core machine), with the load average
before and after. The last line is one JSON object. Figures from one run; nothing asserts.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STAGE_LINE = re.compile(r"\[(\d+)/(\d+)\] (.+?) done in ([0-9.]+) s")


def children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def copy_show(show_yaml: Path, into: Path) -> Path:
    """show.yaml and the folder of pictures it names (``shows/`` beside it) copied."""
    shutil.copy2(show_yaml, into / show_yaml.name)
    pictures = show_yaml.parent / "shows"
    if pictures.is_dir():
        shutil.copytree(pictures, into / "shows")
    return into / show_yaml.name


def run_cli(show_yaml: Path, *flags: str) -> dict:
    """One ``showgen build`` in a fresh process: wall, CPU, the stages it reports."""
    code = "import sys; from showgen.cli import main; sys.exit(main(sys.argv[1:]))"
    cmd = [sys.executable, "-c", code, "build", *flags, show_yaml.name]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    c0, t0 = children_cpu_s(), time.perf_counter()
    proc = subprocess.run(
        cmd, cwd=show_yaml.parent, env=env, capture_output=True, text=True, check=False
    )
    wall, cpu = time.perf_counter() - t0, children_cpu_s() - c0
    if proc.returncode != 0:
        raise SystemExit(f"showgen build {' '.join(flags)} failed:\n{proc.stderr}")
    stages = {m.group(3): float(m.group(4)) for m in STAGE_LINE.finditer(proc.stderr)}
    return {
        "flags": list(flags),
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "stages_s": stages,
        "result": proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else "",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("show", nargs="?", default=str(ROOT / "show.yaml"))
    ap.add_argument("--runs", type=int, default=1, help="builds of each kind (the best is kept)")
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    runs: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="showgen-build-bench-") as tmp:
        show_yaml = copy_show(Path(args.show).resolve(), Path(tmp))
        for name, flags in (("build --no-report", ("--no-report",)), ("build", ())):
            best = None
            for _ in range(max(1, args.runs)):
                r = run_cli(show_yaml, *flags)
                if best is None or r["wall_s"] < best["wall_s"]:
                    best = r
            assert best is not None
            runs[name] = best
            stages = ", ".join(f"{k} {v:.1f}" for k, v in best["stages_s"].items())
            print(
                f"showgen {name}: {best['wall_s']:.1f} s wall (process start to exit), "
                f"{best['cpu_s']:.1f} s CPU with workers; stages (s): {stages}",
                flush=True,
            )
    load_after = os.getloadavg()[0]
    no_report = runs["build --no-report"]
    report_s = runs["build"]["stages_s"].get("report", float("nan"))
    print(f"result: {no_report['result']}")
    print(
        f"build --no-report {no_report['wall_s']:.1f} s (goal < 15 s; < 10 s on an idle "
        f"2-core machine), the report stage {report_s:.1f} s more; load average "
        f"{load_before:.1f} -> {load_after:.1f} on {os.cpu_count()} cores"
    )
    print(
        json.dumps(
            {
                "runs": runs,
                "report_stage_s": report_s,
                "load_avg": [round(load_before, 2), round(load_after, 2)],
                "cores": os.cpu_count(),
            }
        )
    )


if __name__ == "__main__":
    main()
