"""The rehearsal under faults: its wall-clock budget covers the wait before liftoff, a slow
lossy upload does not end it before the flight, the verdict is about the flight, and a
rehearsal of a built folder judges by the show's own tolerances (report.json)."""

from __future__ import annotations

from pathlib import Path

import pytest

from showgen import cli
from showgen.rehearse import RehearsalOptions, load_rehearsed_show, rehearse
from showgen.rehearse.run import MAX_START_WAIT_S, flight_wall_budget_s

SMALL = Path(__file__).parent / "shows" / "small.yaml"
IMAGES = Path(__file__).resolve().parents[1] / "shows" / "images"


def _small_show(folder: Path, tolerances: str | None = None) -> Path:
    text = SMALL.read_text().replace("../../shows/images/", f"{IMAGES}/")
    text = text.replace("output: ../../missions", f"output: {folder / 'missions'}")
    if tolerances is not None:
        old = "rehearsal: {max_deviation_m: 2.0, arrival_tolerance_m: 1.0}"
        assert text.count(old) == 1
        text = text.replace(old, tolerances)
    path = folder / "small.yaml"
    path.write_text(text)
    return path


def test_the_flight_budget_covers_the_wait_before_liftoff() -> None:
    # the drones were started 752 s of show time before liftoff (a lossy preparation), at 20x
    budget = flight_wall_budget_s(-752.0, t_end_s=100.0, grace_s=60.0, speed=20.0)
    assert budget >= (752.0 + 100.0 + 60.0) / 20.0 + 30.0 - 1e-9
    # past liftoff already: nothing to wait for
    assert flight_wall_budget_s(5.0, 100.0, 60.0, 20.0) == pytest.approx(160.0 / 20.0 + 30.0)
    # no clock seen yet: the longest start window
    unknown = flight_wall_budget_s(None, 100.0, 60.0, 20.0)
    assert unknown == pytest.approx(MAX_START_WAIT_S + 160.0 / 20.0 + 30.0)


@pytest.mark.slow
def test_a_built_folder_is_judged_by_its_own_tolerances(tmp_path: Path, capsys) -> None:
    show = _small_show(
        tmp_path,
        "rehearsal: {max_deviation_m: 3.5, arrival_tolerance_m: 1.75, min_separation_m: 1.2}",
    )
    assert cli.main(["build", str(show), "--quiet", "--no-report", "--force"]) == 0
    capsys.readouterr()
    rehearsed = load_rehearsed_show(tmp_path / "missions" / "small-show")
    assert rehearsed.max_deviation_m == 3.5
    assert rehearsed.arrival_tolerance_m == 1.75
    assert rehearsed.min_separation_m == 1.2
    assert not any("defaults used" in n for n in rehearsed.notes), rehearsed.notes


def _about_the_flight(report: dict) -> None:
    """The verdict speaks of the flight: drones flew, telemetry arrived, nothing was cut
    off by the wall-clock bound before or during the show."""
    assert report["telemetry_samples"] > 0
    assert "no telemetry arrived" not in report["breaches"]
    assert "stopped at the wall-clock bound" not in report.get("notes", [])
    assert report["last_show_time_s"] is not None and report["last_show_time_s"] > 0


@pytest.mark.slow
def test_small_show_flies_under_20_percent_loss(tmp_path: Path) -> None:
    report, code = rehearse(_small_show(tmp_path), RehearsalOptions(loss=0.2, quiet=True))
    _about_the_flight(report)
    assert report["upload"]["verified"] == 20, report["upload"]
    assert report["not_started"] == [], report["not_started"]
    assert (code == 0) == (report["verdict"] == "pass")


@pytest.mark.slow
def test_small_show_flies_under_30_percent_loss_and_3_killed(tmp_path: Path) -> None:
    report, code = rehearse(
        _small_show(tmp_path), RehearsalOptions(loss=0.3, kill=3, seed=1, quiet=True)
    )
    _about_the_flight(report)
    killed = {k["drone"] for k in report["faults"]["killed"]}
    assert len(killed) == 3
    assert code == 1 and report["verdict"] == "fail"  # three drones never landed
    assert set(report["unfinished"]) >= killed
    started = {d for d in range(1, 21)} - {e["drone"] for e in report["not_started"]}
    assert len(started) >= 17, report["not_started"]
