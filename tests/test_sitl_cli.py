"""python -m sitl as an operator runs it: from a manifest, fleet.yaml out, clean stop."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml
from sitl_support import Ground, free_udp_port

ROOT = Path(__file__).resolve().parents[1]


def _manifest(path: Path, version: int = 1) -> Path:
    drones = []
    for d in range(1, 4):
        drones.append(
            {
                "id": d,
                "network": (d - 1) // 2,
                "sysid": (d - 1) % 2 + 1,
                "launch": {"lat_deg": 30.75 + d * 1e-5, "lon_deg": 103.93, "alt_amsl_m": 500.0},
                "files": {},
                "items": 0,
                "sha256": {},
            }
        )
    data = {
        "version": version,
        "show": "cli-test",
        "start_utc": "2026-12-31T20:00:00Z",
        "dialect": "ardupilot",
        "drones_per_network": 2,
        "origin": {"lat_deg": 30.75, "lon_deg": 103.93, "alt_amsl_m": 500.0},
        "networks": [{"network": 0, "sysids": [1, 2]}, {"network": 1, "sysids": [1, 1]}],
        "drones": drones,
        "fence": None,
    }
    path.write_text(json.dumps(data))
    return path


def _run(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "sitl", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def test_manifest_fleet_out_and_sigterm(tmp_path):
    manifest = _manifest(tmp_path / "manifest.json")
    fleet_yaml = tmp_path / "fleet.yaml"
    port = free_udp_port()
    with Ground(port) as g0:
        proc = _run(
            "--manifest", str(manifest), "--fleet-out", str(fleet_yaml),
            "--base-port", str(port), "--speed", "5", "--duration", "60",
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 30
            while not fleet_yaml.exists() and time.monotonic() < deadline:
                assert proc.poll() is None, proc.stderr.read()
                time.sleep(0.05)
            data = yaml.safe_load(fleet_yaml.read_text())
            assert data["version"] == 1
            assert data["networks"] == [
                {"network": 0, "connection": f"udpin:127.0.0.1:{port}", "sysids": [1, 2]},
                {"network": 1, "connection": f"udpin:127.0.0.1:{port + 1}", "sysids": [1]},
            ]
            seen = {m.get_srcSystem() for m in g0.collect(2.2) if m.get_type() == "HEARTBEAT"}
            assert seen == {1, 2}
            proc.send_signal(signal.SIGTERM)
            out, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 0, err
    assert "3 vehicles on 2 network(s)" in out and "stopped" in out
    assert "Traceback" not in err


def test_duration_bound_and_count(tmp_path):
    proc = _run("--count", "5", "--base-port", str(free_udp_port()), "--duration", "1")
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "5 vehicles on 1 network(s)" in out


def test_bad_input_gets_one_clear_error(tmp_path):
    manifest = _manifest(tmp_path / "manifest.json", version=7)
    proc = _run("--manifest", str(manifest), "--duration", "1")
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "manifest version 7" in err and "rebuild" in err and "Traceback" not in err
    key = tmp_path / "key"
    key.write_text("not hex")
    proc = _run("--count", "1", "--signing-key", str(key), "--duration", "1")
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "64 hex digits" in err and "Traceback" not in err
    proc = _run("--count", "1", "--loss", "1.5", "--duration", "1")
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "--loss" in err


def test_processes_share_the_fleet_and_end_with_it(tmp_path):
    """--processes 2: every vehicle heard, each network from two processes' sockets; the
    fleet.yaml written once all are up; SIGTERM ends the workers (no orphan)."""
    manifest = _manifest(tmp_path / "manifest.json")
    fleet_yaml = tmp_path / "fleet.yaml"
    port = free_udp_port()
    with Ground(port) as g0, Ground(port + 1) as g1:
        proc = _run(
            "--manifest", str(manifest), "--fleet-out", str(fleet_yaml),
            "--base-port", str(port), "--processes", "2", "--duration", "60",
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 30
            while not fleet_yaml.exists() and time.monotonic() < deadline:
                assert proc.poll() is None, proc.stderr.read()
                time.sleep(0.05)
            data = yaml.safe_load(fleet_yaml.read_text())
            assert [n["sysids"] for n in data["networks"]] == [[1, 2], [1]]
            children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
            assert len(children) == 2
            seen0 = {m.get_srcSystem() for m in g0.collect(2.2) if m.get_type() == "HEARTBEAT"}
            seen1 = {m.get_srcSystem() for m in g1.collect(1.2) if m.get_type() == "HEARTBEAT"}
            assert seen0 == {1, 2} and seen1 == {1}
            proc.send_signal(signal.SIGTERM)
            out, err = proc.communicate(timeout=15)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 0, err
    assert "3 vehicles on 2 network(s) in 2 processes" in out and "stopped" in out
    for pid in children:
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text()
    assert "Traceback" not in err
