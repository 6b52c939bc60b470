"""showgen rehearse end to end on loopback: tests/shows/small.yaml (20 drones, three displays)
built, flown by the sitl fleet (a child process on 127.0.0.1), compared with the plan."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from showgen.errors import ShowgenError
from showgen.rehearse import RehearsalOptions, rehearse
from showgen.rehearse.run import EXIT_FAILED
from showgen.rehearse.sitl_process import SitlOptions, SitlProcess

# every test here flies the small show on the fake fleet: the full suite runs them
pytestmark = pytest.mark.slow

SMALL = Path(__file__).parent / "shows" / "small.yaml"
IMAGES = Path(__file__).resolve().parents[1] / "shows" / "images"
SPEED = 20.0


def _small_show(folder: Path) -> Path:
    """small.yaml with its output in ``folder`` (tests never share a missions folder)."""
    text = SMALL.read_text().replace("../../shows/images/", f"{IMAGES}/")
    text = text.replace("output: ../../missions", f"output: {folder / 'missions'}")
    path = folder / "small.yaml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """One clean rehearsal of the small show (build included), shared by the tests below."""
    folder = tmp_path_factory.mktemp("rehearse")
    show = _small_show(folder)
    report, code = rehearse(show, RehearsalOptions(speed=SPEED, quiet=True))
    return folder / "missions" / "small-show", report, code


def test_small_show_flies_end_to_end(flown):
    missions, report, code = flown
    on_disk = json.loads((missions / "rehearsal.json").read_text())
    assert on_disk["version"] == 1
    assert (missions / "rehearsal.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert report["upload"]["verified"] == 20 and report["not_started"] == []
    assert report["unfinished"] == [], "every drone landed and disarmed"
    assert report["min_separation_m"] >= report["limits"]["min_separation_m"]
    for arrival in report["arrivals"]:
        assert arrival["drones_not_arrived_tracked"] == [], arrival
        assert arrival["max_error_m"] <= report["limits"]["arrival_tolerance_m"]
    # the verdict and the exit code agree with the breaches listed
    assert (code == 0) == (report["verdict"] == "pass") == (report["breaches"] == [])


def test_telemetry_crossed_the_sockets(flown):
    _, report, _ = flown
    # every drone's positions arrived at about one per 0.5 simulated second
    assert report["clock"]["positions_received_fraction"] > 0.8
    per = [d["samples"] for d in report["drones"]]
    assert min(per) > 0.8 * report["clock"]["positions_expected_per_drone"]
    assert report["telemetry_samples"] == sum(per)
    # the flight is not the plan copied back: it deviates, a little, everywhere it flies
    devs = [d["max_dev_m"] for d in report["drones"]]
    assert min(devs) > 0.0
    # and it is what the missions make an ArduCopter fly: within 0.3 m of the builder's own
    # autopilot model of each mission, from the ground to the last display's hold
    for row in report["model_deviation_by_segment"]:
        if row["kind"] in ("takeoff", "transition", "hold"):
            assert row["max_dev_m"] < 0.3, row
    assert report["separation_coverage"] >= 0.95


def test_wind_pushes_the_fleet_within_its_bound(flown, tmp_path):
    missions, calm, _ = flown
    report, _ = rehearse(
        missions, RehearsalOptions(speed=SPEED, wind=True, quiet=True, out=tmp_path)
    )
    wind = report["faults"]["wind_max_accel_ms2"]
    assert wind == pytest.approx(0.5)  # show.yaml's wind.max_force_ms2 (folder: report.json)
    holds = [r for r in report["deviation_by_segment"] if r["kind"] == "hold" and r["max_dev_m"]]
    # in the holds the drones sit still in calm air; the wind moves them, by at most the
    # position loop's steady error per axis (max_accel / omega^2, omega 1.5 rad/s), ~0.22 m
    calm_holds = {r["segment"]: r["max_dev_m"] for r in calm["deviation_by_segment"]}
    bound = np.sqrt(2 + (1 / 3) ** 2) * wind / 1.5**2
    assert max(r["max_dev_m"] for r in holds) > max(calm_holds[r["segment"]] for r in holds) + 0.02
    assert all(r["max_dev_m"] <= calm_holds[r["segment"]] + bound + 0.05 for r in holds)
    assert report["unfinished"] == [] and report["not_started"] == []
    assert report["min_separation_m"] >= report["limits"]["min_separation_m"]


def test_deviation_from_the_plan_within_tolerance(flown):
    _, report, code = flown
    for row in report["deviation_by_segment"]:
        if row["kind"] in ("takeoff", "transition", "hold"):
            assert row["max_dev_m"] <= report["limits"]["max_deviation_m"], row
    assert report["max_deviation_m"] <= report["limits"]["max_deviation_m"]
    assert code == 0


def test_a_killed_drone_is_reported_and_fails_the_rehearsal(flown, tmp_path):
    missions, clean, _ = flown
    # the built folder this time: the plan is rebuilt from the mission files
    report, code = rehearse(
        missions, RehearsalOptions(speed=SPEED, kill=1, seed=3, quiet=True, out=tmp_path)
    )
    assert (tmp_path / "rehearsal.json").exists()
    assert report["plan"]["source"].startswith("missions")
    killed = [k["drone"] for k in report["faults"]["killed"]]
    assert len(killed) == 1
    assert report["unfinished"] == killed
    assert code == EXIT_FAILED and report["verdict"] == "fail"
    assert any("did not land and disarm" in b for b in report["breaches"])
    # it fell silent mid-show: no telemetry after the kill, none invented
    dead = next(d for d in report["drones"] if d["drone"] == killed[0])
    at = report["faults"]["killed"][0]["at_s"]
    assert dead["last_heard_s"] < at + 1.0
    assert dead["samples"] < 0.7 * clean["drones"][killed[0] - 1]["samples"]
    # the rest flew the show: finished, separation held among them
    assert len([d for d in report["drones"] if d["finished"]]) == 19
    assert report["min_separation_m"] >= report["limits"]["min_separation_m"]


def test_a_bad_target_is_one_clear_error(tmp_path):
    with pytest.raises(ShowgenError, match="no such show.yaml or mission folder"):
        rehearse(tmp_path / "nope", RehearsalOptions(quiet=True))
    with pytest.raises(ShowgenError, match="--loss"):
        rehearse(tmp_path, RehearsalOptions(loss=1.5, quiet=True))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead too (its parent has not reaped it yet)
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_the_sitl_process_ends_with_its_owner(flown, tmp_path):
    missions, _, _ = flown
    fp = SitlProcess(missions / "manifest.json", tmp_path, SitlOptions(speed=1.0, lead_s=60))
    pid = None
    with pytest.raises(RuntimeError, match="mid-rehearsal"):
        with fp:
            assert fp.proc is not None
            pid = fp.proc.pid
            assert _alive(pid)
            assert "udpin:127.0.0.1:" in fp.fleet_yaml.read_text()
            with pytest.raises(ShowgenError, match="already running"):
                fp.start()
            raise RuntimeError("an error mid-rehearsal")
    assert pid is not None and not _alive(pid)
    fp.close()  # twice is harmless


def test_ctrl_c_ends_the_fleet(flown, tmp_path):
    """A user's Ctrl-C during the rehearsal: exit 130, and the fake fleet is gone."""
    missions, _, _ = flown
    proc = subprocess.Popen(
        [sys.executable, "-m", "showgen.cli", "rehearse", str(missions), "--speed", "1",
         "--out", str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        child = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and child is None:
            kids = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
            for k in kids:
                cmd = Path(f"/proc/{k}/cmdline").read_bytes().split(b"\0")
                if b"sitl" in cmd:
                    child = int(k)
            time.sleep(0.1)
        assert child is not None, "the rehearsal never started its fleet"
        time.sleep(1.0)  # let it get into the upload or the flight
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 130, err
        deadline = time.monotonic() + 10
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(child)
        assert not (tmp_path / "rehearsal.json").exists()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def test_choose_clock_keeps_telemetry_in_budget():
    from showgen.rehearse.run import MAX_INTERVAL_S, choose_clock, positions_budget

    for n in (20, 100, 900, 5000):
        speed, interval = choose_clock(n)
        assert 1.0 <= speed <= 20.0 and 0.5 <= interval <= 1.0
        # positions a wall second the fleet is asked for: within the measured budget
        assert n * speed / interval <= max(positions_budget(n), n / interval) + 1e-6
    assert choose_clock(20) == (20.0, 0.5)  # a small fleet flies at the fastest clock
    # an asked-for speed thins the positions out instead of flooding the socket
    speed, interval = choose_clock(900, speed=10.0)
    assert speed == 10.0 and interval == MAX_INTERVAL_S
    assert choose_clock(20, speed=10.0) == (10.0, 0.5)
