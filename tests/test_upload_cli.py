"""The operator's path, from the command line: build a small show, start the fake fleet with
`python -m sitl --manifest ... --fleet-out ...`, `showgen upload` it (exit 0, table, JSON),
then the same with a vehicle missing (exit 1, naming it). Loopback only, bounded in time."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from upload_kit import free_port_block

from showgen.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def built_show(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tests/shows/small.yaml built into a temporary folder (its 20 drones' mission set)."""
    tmp = tmp_path_factory.mktemp("small-show")
    text = (ROOT / "tests" / "shows" / "small.yaml").read_text()
    text = text.replace("../../shows/images/", f"{ROOT / 'shows' / 'images'}/")
    text = text.replace("output: ../../missions", f"output: {tmp / 'missions'}")
    show = tmp / "small.yaml"
    show.write_text(text)
    assert main(["build", str(show), "--no-report", "--quiet"]) == 0
    folder = tmp / "missions" / "small-show"
    assert (folder / "manifest.json").exists()
    return folder


def _start_fleet(manifest: Path, fleet_yaml: Path) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--manifest", str(manifest), "--fleet-out", str(fleet_yaml),
         "--base-port", str(free_port_block(1))],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    deadline = time.monotonic() + 30
    while not fleet_yaml.exists():
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        assert time.monotonic() < deadline, "the sitl fleet wrote no fleet.yaml in 30 s"
        time.sleep(0.1)
    return proc


def _stop(proc: subprocess.Popen[bytes]) -> None:
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _upload(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "showgen.cli", "upload", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def test_build_then_fleet_then_upload_exits_0(built_show: Path, tmp_path: Path) -> None:
    manifest = json.loads((built_show / "manifest.json").read_text())
    n = len(manifest["drones"])
    fleet_yaml = tmp_path / "fleet.yaml"
    proc = _start_fleet(built_show / "manifest.json", fleet_yaml)
    try:
        dry = _upload(str(built_show), "--fleet", str(fleet_yaml), "--dry-run", "--fence")
        assert dry.returncode == 0, dry.stderr
        assert f"{n} drones" in dry.stdout and "nothing sent" in dry.stdout
        report = tmp_path / "upload.json"
        run = _upload(str(built_show), "--fleet", str(fleet_yaml), "--fence", "--json", str(report))
        assert run.returncode == 0, run.stdout + run.stderr
        assert f"{n} of {n} drones verified" in run.stdout
        rows = [ln.split() for ln in run.stdout.splitlines()[1 : n + 1]]
        assert all(r[4] == "verified" for r in rows) and len(rows) == n
        doc = json.loads(report.read_text())
        assert doc["version"] == 1 and doc["ok"] and doc["verified"] == n
        items = {d["id"]: d["items"] for d in manifest["drones"]}
        assert all(d["items"] == items[d["drone"]] for d in doc["drones"])
        # progress lines on stderr when it is not a terminal, one per drone
        assert len([ln for ln in run.stderr.splitlines() if ": verified," in ln]) == n
    finally:
        _stop(proc)


def test_missing_vehicle_exits_1_naming_it(built_show: Path, tmp_path: Path) -> None:
    # a fleet that lacks drone 20: the manifest's fleet.yaml still lists it, nobody answers
    manifest = json.loads((built_show / "manifest.json").read_text())
    short = dict(manifest, drones=manifest["drones"][:-1], networks=manifest["networks"])
    short_path = tmp_path / "short-manifest.json"
    short_path.write_text(json.dumps(short))
    fleet_yaml = tmp_path / "fleet.yaml"
    proc = _start_fleet(short_path, fleet_yaml)
    try:
        last = manifest["drones"][-1]
        doc = yaml.safe_load(fleet_yaml.read_text())
        doc["networks"][0]["sysids"].append(last["sysid"])
        fleet_yaml.write_text(yaml.safe_dump(doc))
        run = _upload(
            str(built_show),
            "--fleet",
            str(fleet_yaml),
            "--heartbeat-timeout",
            "3",
            "--only",
            f"1,{last['id']}",
        )
        assert run.returncode == 1, run.stdout + run.stderr
        assert (
            f"drone {last['id']} (network 0, sysid {last['sysid']}) not verified: no HEARTBEAT"
            in run.stderr
        )
        assert f"--only {last['id']}" in run.stderr
        assert "1 of 2 drones verified" in run.stdout
    finally:
        _stop(proc)
