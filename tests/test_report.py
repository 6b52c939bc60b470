"""The report: report.json, the memo rendered from it, the figures, the animation.

Most tests use a small show built by hand (16 drones, two displays) so they run in seconds
and do not depend on the other stages; ``test_small_show_end_to_end`` runs the real pipeline
on tests/shows/small.yaml once the stages are in.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from showgen import report
from showgen.config import load_show
from showgen.errors import ShowgenError
from showgen.model import (
    EDGE_OPERATORS,
    Choreography,
    DisplayFormation,
    DroneMission,
    Formation,
    MissionItem,
    Segment,
    Trajectories,
    Transition,
    ValidationResult,
    Violation,
)
from showgen.report import animation, figures
from showgen.report._format import renderings
from showgen.report.memo import FigureRef, memo_blocks, to_html, to_markdown

SHOW_YAML = """
version: 1
name: tiny-show
site:
  origin: {lat_deg: 30.7503, lon_deg: 103.9306, alt_amsl_m: 500.0}
  heading_deg: 0.0
fleet: {count: 16}
launch: {rows: 4, cols: 4, spacing_m: 3.0}
limits:
  min_separation_m: 1.5
  max_speed_h_ms: 10.0
  max_speed_v_ms: 2.0
  max_accel_ms2: 4.0
  max_altitude_m: 150.0
  geofence: {box_m: 400.0}
displays:
  - {name: ring, image: ring.png, plane: vertical, size_m: 20, hold_s: 10}
  - {name: logo2026, image: logo.png, plane: vertical, size_m: 20, hold_s: 10}
timing: {start_utc: "2026-12-31T20:00:00Z"}
report: {animation_fps: 5, animation_seconds: 4, flight_time_s: 1200}
wind: {runs: 10}
"""

N = 16


@dataclasses.dataclass
class Tiny:
    show: Any
    displays: list[DisplayFormation]
    choreo: Choreography
    planned: ValidationResult
    flown: ValidationResult
    missions: list[DroneMission]
    wind: dict
    timings: dict

    def summary(self, **changes: Any) -> dict:
        args = dict(self.__dict__)
        args.update(changes)
        return report.summarize(
            args["show"],
            displays=args["displays"],
            choreo=args["choreo"],
            check_planned=args["planned"],
            check_flown=args["flown"],
            missions=args["missions"],
            wind=args["wind"],
            stage_timings=args["timings"],
        )


def _display(name: str, lit_pts: np.ndarray, rgb: tuple[int, int, int]) -> DisplayFormation:
    spares = np.column_stack(
        [
            np.linspace(-20, -5, N - len(lit_pts)),
            np.zeros(N - len(lit_pts)),
            np.full(N - len(lit_pts), 10.0),
        ]
    )
    pos = np.vstack([lit_pts, spares])
    lit = np.arange(N) < len(lit_pts)
    colors = np.where(lit[:, None], np.array(rgb, dtype=np.uint8), 0).astype(np.uint8)
    rng = np.random.default_rng(len(name))
    maps = {op: rng.random((30, 40)) > 0.8 for op in EDGE_OPERATORS}
    return DisplayFormation(
        formation=Formation(name, pos, colors, lit),
        operator="canny",
        operator_rule="auto: fewest edge pixels that still cover the outline",
        edge_pixel_counts={op: int(m.sum()) for op, m in maps.items()},
        edge_maps=maps,
        image_rgb=(rng.random((30, 40, 3)) * 255).astype(np.uint8),
        point_count=int(len(lit_pts)),
        plane="vertical",
        altitude_m=None,
        distance_m=45.11,
        extent_m=20.0,
        viewing_angle_deg=25.0,
        spacing_m=2.13,
        min_pairwise_distance_m=2.6,
        capacity=40,
        binding_limit="the configured size",
        nn_spread={"mean_m": 2.7, "max_m": 3.1},
    )


def wind_dict(min_sep: list[float], arrival: list[float]) -> dict:
    """A sensitivity result of showgen.wind's shape (the keys the report reads)."""
    runs = len(min_sep)
    stats = {
        "min": min(min_sep),
        "p5": min(min_sep),
        "p50": float(np.median(min_sep)),
        "p95": max(min_sep),
        "max": max(min_sep),
    }
    worst = int(np.argmin(min_sep))
    return {
        "version": 1,
        "settings": {"runs": runs, "max_force_ms2": 0.5, "gust_s": 3.0, "seed": 0},
        "min_separation_m": {**stats, "per_run": list(min_sep)},
        "worst": {"run": worst, "drone_ids": [4, 5], "t_s": 35.0, "distance_m": min_sep[worst]},
        "runs_below_limit": int(sum(x < 1.5 for x in min_sep)),
        "max_deviation_m": {"per_run": [a * 1.5 for a in arrival]},
        "arrival_error_m": [
            {"transition": "to ring", "t_s": 30.0, "max_m": max(arrival), "per_run_max_m": arrival},
            {"transition": "to logo2026", "t_s": 60.0, "max_m": 0.1, "per_run_max_m": [0.1] * runs},
        ],
    }


def tiny(tmp_path: Path) -> Tiny:
    (tmp_path / "show.yaml").write_text(SHOW_YAML)
    show = load_show(tmp_path / "show.yaml")
    g = (np.arange(4) - 1.5) * 3.0
    launch = np.array([[x, y, 0.0] for y in g for x in g])
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ring = np.column_stack([8 * np.cos(ang), np.zeros(12), 30 + 8 * np.sin(ang)])
    side = np.linspace(-6, 6, 4)
    square = np.array(
        [[x, 0.0, 24.0] for x in side]
        + [[x, 0.0, 36.0] for x in side]
        + [[-6.0, 0.0, 28.0], [-6.0, 0.0, 32.0], [6.0, 0.0, 28.0], [6.0, 0.0, 32.0]]
    )
    d1 = _display("ring", ring, (255, 60, 20))
    d2 = _display("logo2026", square, (40, 120, 255))
    takeoff = launch + [0, 0, 5.0]
    # (formation in drone order, colours, t at arrival); drone i takes slot i here
    stops = [
        (launch, np.zeros((N, 3), np.uint8), 0.0),
        (takeoff, np.zeros((N, 3), np.uint8), 10.0),
        (d1.formation.positions, d1.formation.colors, 30.0),
        (d1.formation.positions, d1.formation.colors, 40.0),
        (d2.formation.positions, d2.formation.colors, 60.0),
        (d2.formation.positions, d2.formation.colors, 70.0),
        (launch, np.zeros((N, 3), np.uint8), 90.0),
    ]
    t = np.arange(0.0, 90.5, 1.0)
    pos = np.empty((N, len(t), 3))
    col = np.zeros((N, len(t), 3), np.uint8)
    for (p0, _c0, t0), (p1, c1, t1) in zip(stops[:-1], stops[1:], strict=True):
        m = (t >= t0) & (t <= t1)
        a = ((t[m] - t0) / (t1 - t0))[None, :, None]
        pos[:, m] = p0[:, None] * (1 - a) + p1[:, None] * a
        col[:, m] = c1[:, None]
    kinds = ["takeoff", "transition", "hold", "transition", "hold", "landing"]
    names = ["takeoff", "to ring", "ring", "to logo2026", "logo2026", "landing"]
    segs = tuple(
        Segment(nm, kd, stops[i][2], stops[i + 1][2], int(stops[i][2]), int(stops[i + 1][2]))
        for i, (nm, kd) in enumerate(zip(names, kinds, strict=True))
    )
    transitions = tuple(
        Transition(
            nm,
            "a",
            "b",
            np.arange(N),
            "straight",
            "squared",
            123.456,
            31.4,
            0.0012,
            stops[i][2],
            stops[i + 1][2] - stops[i][2],
            {"capt_bound_m": 1.506, "method": "sort"},
        )
        for i, nm in enumerate(names)
        if kinds[i] in ("takeoff", "transition", "landing")
    )
    choreo = Choreography(launch, launch, transitions, Trajectories(t, pos, col, segs))
    check = ValidationResult(2.1213, (3, 4, 35.0), 1.871, 1.25, 0.6, 38.0, ())
    flown = ValidationResult(2.0987, (3, 4, 35.5), 1.93, 1.31, 0.71, 38.02, ())
    item = MissionItem(0, 3, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 307503000, 1039306000, 5.0)
    missions = [
        DroneMission(i + 1, i // 10, i % 10 + 1, np.zeros(3), np.zeros((3, 3)), (item,) * (20 + i))
        for i in range(N)
    ]
    rng = np.random.default_rng(1)
    wind = wind_dict(list(1.9 + 0.1 * rng.random(10)), list(0.2 + 0.1 * rng.random(10)))
    timings = {"formations": 0.51, "choreography": 1.25, "validation": 0.33}
    return Tiny(show, [d1, d2], choreo, check, flown, missions, wind, timings)


# ---------------------------------------------------------------- report.json


def test_summary_is_strict_json_with_the_issues_keys(tmp_path: Path) -> None:
    s = tiny(tmp_path).summary()
    text = json.dumps(s, allow_nan=False)
    assert json.loads(text) == s
    assert s["version"] == report.REPORT_VERSION
    for key in (
        "drone_count",
        "launch_area_m2",
        "displays",
        "min_separation_m",
        "max_speed_h_ms",
        "max_speed_v_ms",
        "max_accel_ms2",
        "duration_s",
        "violations",
        "transitions",
        "flown",
        "mission_items_max",
        "mission_items_total",
        "networks",
        "airspace",
        "battery",
        "wind",
        "limits",
        "stage_s",
        "recommendation",
    ):
        assert key in s, key
    assert s["drone_count"] == N
    assert s["launch_area_m2"] == pytest.approx(81.0)
    assert s["duration_s"] == pytest.approx(90.0)
    d = s["displays"][0]
    for key in (
        "name",
        "operator",
        "operator_rule",
        "edge_pixel_counts",
        "point_count",
        "distance_m",
        "extent_m",
        "viewing_angle_deg",
        "min_pairwise_distance_m",
        "binding_limit",
    ):
        assert key in d, key
    assert set(d["edge_pixel_counts"]) == set(EDGE_OPERATORS)
    assert d["point_count"] == 12 and d["spare_count"] == 4
    for tr in s["transitions"]:
        for key in (
            "name",
            "planner",
            "objective",
            "assignment_cost",
            "longest_flight_m",
            "duration_s",
            "solve_s",
            "details",
        ):
            assert key in tr, key
    assert s["flown"]["min_separation_m"] == pytest.approx(2.099)
    assert s["mission_items_max"] == 20 + N - 1
    assert s["mission_items_total"] == sum(20 + i for i in range(N))
    assert s["battery"]["margin_s"] == pytest.approx(1200 - 90)
    # the box the show needs: spares parked at east -20, the ring reaches 8; plus the margin
    air = s["airspace"]
    assert air["occupied_m"]["east_m"] == pytest.approx([-20.0, 8.0], abs=1e-6)
    assert air["requested_m"]["east_m"][0] == pytest.approx(-20.0 - air["margin_m"])
    assert air["margin_m"] == pytest.approx(20.0)  # 2 s at 10 m/s
    assert air["geofence_margin_m"] == pytest.approx(200.0 - 20.0)
    assert air["ceiling_margin_m"] == pytest.approx(150.0 - 38.0)
    assert s["recommendation"]["verdict"] == "hold"


def test_nan_in_a_stage_result_becomes_null(tmp_path: Path) -> None:
    t = tiny(tmp_path)
    t.wind["arrival_error_m"][0]["per_run_max_m"] = [float("nan")] * 10
    s = t.summary(
        planned=dataclasses.replace(t.planned, max_accel_ms2=float("nan")),
    )
    json.dumps(s, allow_nan=False)
    assert s["max_accel_ms2"] is None


# ---------------------------------------------------------------- every number of the memo


NUMBER = re.compile(r"(?<![0-9A-Za-z])-?[0-9]+(?:\.[0-9]+)?")


def _leaves(obj: Any, skip: tuple[str, ...] = ()) -> tuple[list[float], list[str]]:
    nums: list[float] = []
    strs: list[str] = []

    def walk(o: Any) -> None:
        if isinstance(o, dict):
            for k, v in o.items():
                if k not in skip:
                    walk(v)
        elif isinstance(o, list):
            for v in o:
                walk(v)
        elif isinstance(o, bool):
            pass
        elif isinstance(o, int | float):
            nums.append(o)
        elif isinstance(o, str):
            strs.append(o)

    walk(obj)
    return nums, strs


def numbers_not_from(summary: dict, text: str) -> list[str]:
    """Numbers in ``text`` that are no rendering of a value of ``summary``.

    Text values of report.json (names, times, the other stages' own words) are taken out
    first; the recommendation's sentences are not, so their numbers are checked too. A
    number may be a value or its magnitude ("short by 30 s" quotes a margin of -30 s).
    """
    nums, _ = _leaves(summary)
    _, strs = _leaves(summary, skip=("recommendation",))
    allowed: set[str] = set()
    for v in nums:
        allowed |= renderings(v) | renderings(abs(v))
    for st in sorted({x for x in strs if re.search(r"[0-9]", x)}, key=len, reverse=True):
        text = text.replace(st, " ")
    return [m for m in NUMBER.findall(text) if m not in allowed]


class _Text(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.parts: list[str] = []
        self._skip = 0

    def handle_starttag(self, tag: str, attrs: Any) -> None:
        self._skip += tag in ("style", "script")

    def handle_endtag(self, tag: str) -> None:
        self._skip -= tag in ("style", "script")

    def handle_data(self, data: str) -> None:
        if not self._skip:
            self.parts.append(data)


def html_text(page: str) -> str:
    p = _Text()
    p.feed(page)
    return " ".join(p.parts)


FIGS = [FigureRef("operators_logo2026.png", "Edge operators: logo2026", "caption")]


def test_every_number_in_the_memo_is_a_value_of_report_json(tmp_path: Path) -> None:
    s = tiny(tmp_path).summary()
    blocks = memo_blocks(s, FIGS)
    md = to_markdown(blocks)
    assert len(NUMBER.findall(md)) > 80  # the memo does quote numbers
    assert numbers_not_from(s, md) == []
    page = to_html(blocks, {"operators_logo2026.png": b"\x89PNG fake"}, "memo")
    assert numbers_not_from(s, html_text(page)) == []


def test_the_check_catches_a_number_typed_into_the_text(tmp_path: Path) -> None:
    s = tiny(tmp_path).summary()
    md = to_markdown(memo_blocks(s, FIGS))
    assert numbers_not_from(s, md + "\nThe show needs 4242.42 m of runway.\n") == ["4242.42"]


def test_the_memo_is_rendered_from_the_dict(tmp_path: Path) -> None:
    s = tiny(tmp_path).summary()
    s["flown"]["min_separation_m"] = 7.777
    s["drone_count"] = 4321
    s["battery"]["margin_pct"] = 55.55
    md = to_markdown(memo_blocks(s, FIGS))
    assert "7.78 m as flown" in md
    assert "4321" in md
    assert "55.5 %" in md or "55.6 %" in md


def test_numbers_in_a_failing_memo_also_come_from_report_json(tmp_path: Path) -> None:
    t = tiny(tmp_path)
    bad = Violation("separation", (4, 5), 35.0, 0.5, 1.5, "drones 4 and 5 at 0.50 m")
    t.wind = wind_dict([1.0] * 10, [0.2] * 10)
    s = t.summary(
        flown=dataclasses.replace(t.flown, violations=(bad,), min_separation_m=0.5),
        show=dataclasses.replace(
            t.show, report=dataclasses.replace(t.show.report, flight_time_s=60.0)
        ),
    )
    assert s["recommendation"]["verdict"] == "do_not_hold"
    md = to_markdown(memo_blocks(s, FIGS))
    assert numbers_not_from(s, md) == []


# ---------------------------------------------------------------- the recommendation


def test_recommendation_holds_when_every_limit_holds(tmp_path: Path) -> None:
    r = tiny(tmp_path).summary()["recommendation"]
    assert r["verdict"] == "hold"
    assert r["headline"].startswith("Hold the show:")
    assert not r["blockers"] and not r["conditions"]


@pytest.mark.parametrize("where", ["planned", "flown"])
def test_recommendation_refuses_a_planted_violation(tmp_path: Path, where: str) -> None:
    t = tiny(tmp_path)
    bad = Violation("separation", (4, 5), 35.0, 0.5, 1.5, "drones 4 and 5 at 0.50 m")
    result = dataclasses.replace(getattr(t, where), violations=(bad,), min_separation_m=0.5)
    s = t.summary(**{where: result})
    r = s["recommendation"]
    assert r["verdict"] == "do_not_hold"
    assert r["headline"].startswith("Do not hold the show:")
    assert r["blockers"][0].startswith("1 limit is broken as ")
    assert "drones 4 and 5 come 0.50 m apart at t = 35.0 s (limit 1.50 m)" in r["blockers"][0]
    assert "Do not hold the show" in to_markdown(memo_blocks(s, FIGS))


def test_recommendation_with_battery_short_and_battery_tight(tmp_path: Path) -> None:
    t = tiny(tmp_path)

    def with_flight_time(sec: float) -> dict:
        rep = dataclasses.replace(t.show.report, flight_time_s=sec)
        return t.summary(show=dataclasses.replace(t.show, report=rep))["recommendation"]

    short = with_flight_time(80.0)  # the show lasts 90 s
    assert short["verdict"] == "do_not_hold"
    assert "longer than the 80 s flight time (short by 10 s)" in short["blockers"][0]
    tight = with_flight_time(100.0)  # 10 % left, under the 20 % reserve
    assert tight["verdict"] == "hold_if"
    assert "at least 112 s" in tight["conditions"][0]  # 90 s / (1 - 0.2) = 112.5
    assert with_flight_time(1200.0)["verdict"] == "hold"


def test_recommendation_follows_the_wind_replays(tmp_path: Path) -> None:
    t = tiny(tmp_path)
    some = wind_dict([2.0] * 8 + [1.2, 1.4], [0.2] * 10)
    r = t.summary(wind=some)["recommendation"]
    assert r["verdict"] == "hold_if"
    assert "2 of 10 runs came as close as 1.20 m" in r["conditions"][0]
    most = wind_dict([1.0] * 7 + [2.0] * 3, [0.2] * 10)
    r = t.summary(wind=most)["recommendation"]
    assert r["verdict"] == "do_not_hold"
    assert "7 of 10 runs below it" in r["blockers"][0]
    none = t.summary(wind={})
    assert none["recommendation"]["verdict"] == "hold"
    assert any("not measured" in n for n in none["recommendation"]["notes"])


def test_recommendation_refuses_a_show_outside_the_geofence(tmp_path: Path) -> None:
    t = tiny(tmp_path)
    lim = t.show.limits
    fence = dataclasses.replace(lim.geofence, polygon_en_m=((-17, -5), (5, -5), (5, 5), (-17, 5)))
    show = dataclasses.replace(t.show, limits=dataclasses.replace(lim, geofence=fence))
    s = t.summary(show=show)
    assert s["airspace"]["geofence_margin_m"] == pytest.approx(-3.0)
    assert s["recommendation"]["verdict"] == "do_not_hold"
    assert "leaves the geofence by 3.0 m" in s["recommendation"]["blockers"][0]


def test_one_line(tmp_path: Path) -> None:
    s = tiny(tmp_path).summary()
    line = report.one_line(s, Path("missions/tiny-show"))
    assert line == (
        "tiny-show: 16 drones, 90 s, min separation 2.10 m as flown (limit 1.50 m); "
        "recommendation: hold; missions in missions/tiny-show"
    )


# ---------------------------------------------------------------- files


@pytest.mark.slow
def test_write_report_writes_figures_animation_and_memo(tmp_path: Path) -> None:
    t = tiny(tmp_path)
    s = t.summary()
    out = tmp_path / "report"
    report.write_report(out, t.show, t.displays, t.choreo, s)
    pngs = sorted(out.glob("*.png"))
    names = {p.name for p in pngs}
    for want in (
        "operators_ring.png",
        "operators_logo2026.png",
        "launch_grid.png",
        "formation_ring.png",
        "formation_logo2026.png",
        "trails_to_ring.png",
        "trails_takeoff.png",
        "views_ring.png",
        "safety_over_time.png",
        "airspace.png",
        "wind_sensitivity.png",
    ):
        assert want in names, want
    for p in pngs:
        with Image.open(p) as im:
            im.verify()
            assert im.format == "PNG" and im.size[0] > 300
    with Image.open(out / "show.gif") as gif:
        # 4 s at 5 fps; Pillow merges identical frames and adds up their durations
        assert 2 <= gif.n_frames <= 20
        total_ms = 0
        for i in range(gif.n_frames):
            gif.seek(i)
            total_ms += gif.info["duration"]
        assert total_ms == pytest.approx(4000, abs=50)
        gif.seek(0)
        rgb = gif.convert("RGB")
        corner = np.array(rgb.getpixel((5, 5)))
        assert corner.max() < 60  # a dark sky
    md = (out / "memo.md").read_text()
    for p in pngs:
        assert f"]({p.name})" in md
    assert "](show.gif)" in md
    page = (out / "memo.html").read_text()
    embedded = [
        base64.b64decode(x) for x in re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    ]
    assert sorted(embedded) == sorted(p.read_bytes() for p in pngs)
    assert "data:image/gif;base64," in page
    assert not re.search(r'src="(?!data:)', page)  # self-contained
    assert numbers_not_from(s, html_text(page)) == []
    assert not list(out.glob(".*"))  # no temporary files left behind


def test_no_animation_when_switched_off(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(figures, "all_figures", lambda *a: [])  # only the animation matters here
    t = tiny(tmp_path)
    rep = dataclasses.replace(t.show.report, animation=False)
    show = dataclasses.replace(t.show, report=rep)
    report.write_report(tmp_path / "r", show, t.displays, t.choreo, t.summary(show=show))
    assert not (tmp_path / "r" / "show.gif").exists()
    assert "show.gif" not in (tmp_path / "r" / "memo.md").read_text()


# ---------------------------------------------------------------- the audience's view


def test_audience_camera_stands_in_front_of_the_display(tmp_path: Path) -> None:
    t = tiny(tmp_path)
    cam = animation.audience_camera(t.displays, heading_deg=0.0)
    # the displays lie in the plane north = 0; the audience 45.11 m south, facing north
    assert cam.position[1] == pytest.approx(-45.11)
    assert cam.position[0] == pytest.approx(0.0, abs=1e-9)
    assert cam.forward[0] == pytest.approx(0.0, abs=1e-9) and cam.forward[1] > 0
    assert cam.pitch_deg == pytest.approx(np.degrees(np.arctan2(30.0 - 1.7, 45.11)))
    xy, front = cam.project(np.array([[0.0, 0.0, 30.0], [5.0, 0.0, 30.0], [0.0, -60.0, 1.7]]))
    assert front.tolist() == [True, True, False]  # the last is behind the audience
    assert xy[1, 0] > xy[0, 0]  # east is on the audience's right when facing north
    east = animation.audience_camera(t.displays, heading_deg=90.0)
    assert east.forward[0] > 0.8 and abs(east.forward[1]) < 1e-9 and east.position[0] < -40


def test_positions_at_interpolates_between_keyframes(tmp_path: Path) -> None:
    traj = tiny(tmp_path).choreo.trajectories
    p, c = animation.positions_at(traj, np.array([0.0, 5.5, 90.0]))
    assert p[1] == pytest.approx(0.5 * (traj.positions[:, 5] + traj.positions[:, 6]))
    assert p[2] == pytest.approx(traj.positions[:, -1])
    assert c.shape == (3, N, 3) and c.dtype == np.uint8


def test_nearest_neighbour_over_time_matches_brute_force(tmp_path: Path) -> None:
    traj = tiny(tmp_path).choreo.trajectories
    t, d = figures.nearest_neighbour_over_time(traj)
    k = len(traj.t) // 2
    p = traj.positions[:, k]
    dd = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(N) * 1e9
    assert d[k] == pytest.approx(dd.min())


def test_many_violations_are_counted_and_the_first_listed(tmp_path: Path) -> None:
    t = tiny(tmp_path)
    many = tuple(
        Violation("speed_h", (i + 1,), 20.0 + i, 11.0 + i / 10, 10.0, f"drone {i + 1} too fast")
        for i in range(12)
    )
    s = t.summary(flown=dataclasses.replace(t.flown, violations=many))
    assert s["flown"]["violation_count"] == 12
    r = s["recommendation"]
    assert r["verdict"] == "do_not_hold"
    assert r["blockers"] == [
        "12 limits are broken as the missions fly it; the worst: drone 1 flies at 11.00 m/s "
        "at t = 20.0 s (limit 10.00 m/s)"
    ]
    md = to_markdown(memo_blocks(s, FIGS))
    assert "Limits broken as the missions fly it: 12, the first 10 listed" in md
    assert "drone 10 flies at 11.90 m/s" in md and "drone 11 flies" not in md
    assert numbers_not_from(s, md) == []


def _small_in(tmp_path: Path, **report_keys: Any) -> Path:
    """tests/shows/small.yaml copied into tmp_path: images by absolute path, output beside it."""
    small = Path(__file__).parent / "shows" / "small.yaml"
    if not small.exists():
        pytest.skip("tests/shows/small.yaml is not in yet")
    images = (small.parent / ".." / ".." / "shows" / "images").resolve()
    text = small.read_text().replace("../../shows/images", str(images))
    text = re.sub(r"(?m)^output:.*$", "output: out", text)
    keys = ", ".join(f"{k}: {v}" for k, v in report_keys.items())
    text = re.sub(r"(?m)^report:.*$", "report: {" + keys + "}", text)
    path = tmp_path / "show.yaml"
    path.write_text(text)
    return path


def test_report_command_needs_a_build_from_the_same_show_yaml(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from showgen import cli

    path = _small_in(tmp_path, animation="false")
    assert cli.main(["report", str(path), "--quiet"]) == cli.EXIT_ERROR
    assert "run `showgen build" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing half-written
    out = tmp_path / "out" / "small-show"
    out.mkdir(parents=True)
    (out / "manifest.json").write_text("{}")
    (out / "report.json").write_text(json.dumps({"version": report.REPORT_VERSION}))
    assert cli.main(["report", str(path), "--quiet"]) == cli.EXIT_ERROR
    assert "changed since" in capsys.readouterr().err


# ---------------------------------------------------------------- the real pipeline


@pytest.mark.slow
def test_report_command_rewrites_the_report_of_a_build(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for mod in ("showgen.formation", "showgen.choreograph", "showgen.wind"):
        pytest.importorskip(mod)
    from showgen import cli

    path = _small_in(tmp_path, animation="false")
    if cli.main(["build", str(path), "--quiet", "--no-report"]) != cli.EXIT_OK:
        pytest.skip("the small show does not build yet: " + capsys.readouterr().err.strip())
    out = tmp_path / "out" / "small-show"
    assert not (out / "report").exists()
    built = json.loads((out / "report.json").read_text())
    capsys.readouterr()
    assert cli.main(["report", str(path), "--quiet"]) == cli.EXIT_OK
    assert capsys.readouterr().out.startswith(f"small-show: {built['drone_count']} drones")
    again = json.loads((out / "report.json").read_text())
    assert again["config_sha256"] == built["config_sha256"]
    assert again["min_separation_m"] == built["min_separation_m"]  # the stages are deterministic
    # real data through the memo: still every number from report.json
    assert numbers_not_from(again, (out / "report" / "memo.md").read_text()) == []
    page = (out / "report" / "memo.html").read_text()
    assert numbers_not_from(again, html_text(page)) == []
    with Image.open(out / "report" / "safety_over_time.png") as im:
        assert im.format == "PNG"
    assert (out / "manifest.json").exists()  # the missions are left as built


# ---------------------------------------------------------------- report.json read back


def _report_json() -> dict:
    return {
        "version": report.REPORT_VERSION,
        "show": "tiny",
        "config_sha256": "0" * 64,
        "start_utc": "2030-01-01T20:00:00Z",
        "firmware": "ardupilot",
        "drone_count": 4,
        "site": {"lat_deg": 30.0, "lon_deg": 104.0, "alt_amsl_m": 500.0, "heading_deg": 10.0},
        "limits": {
            "min_separation_m": 1.5,
            "max_speed_h_ms": 8.0,
            "max_speed_v_ms": 2.0,
            "max_accel_ms2": 3.0,
            "max_altitude_m": 120.0,
        },
        "rehearsal": {"max_deviation_m": 3.5, "arrival_tolerance_m": 1.75, "min_separation_m": 1.2},
        "segments": [
            {"name": "takeoff", "kind": "takeoff", "t_start_s": 0.0, "t_end_s": 8.0},
            {"name": "landing", "kind": "landing", "t_start_s": 8.0, "t_end_s": 20.0},
        ],
        "choreography": {"sample_s": 0.25},
        "wind": {"settings": {"max_force_ms2": 0.7}},
    }


def test_read_report_types_what_a_rehearsal_needs(tmp_path: Path) -> None:
    path = tmp_path / "report.json"
    path.write_text(json.dumps(_report_json()))
    got = report.read_report(path)
    assert got.site.heading_deg == 10.0 and got.limits.max_speed_h_ms == 8.0
    assert got.rehearsal.min_separation_m == 1.2 and got.rehearsal.max_deviation_m == 3.5
    assert [s.kind for s in got.segments] == ["takeoff", "landing"]
    assert got.sample_s == 0.25 and got.wind_max_force_ms2 == 0.7
    assert got.start_utc.isoformat() == "2030-01-01T20:00:00+00:00"


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda d: d.update(version=99), "version 99, this showgen reads 1"),
        (lambda d: d.pop("version"), "version None, this showgen reads 1"),
        (lambda d: d.pop("rehearsal"), "report.json: rehearsal is missing"),
        (lambda d: d["limits"].pop("max_speed_v_ms"), "limits.max_speed_v_ms is missing"),
        (lambda d: d["site"].update(lat_deg="north"), "site.lat_deg is 'north', not a number"),
        (lambda d: d.update(site=3), "site is 3, not a table"),
        (lambda d: d["segments"][1].pop("t_end_s"), "segments[1].t_end_s is missing"),
        (lambda d: d.update(segments=[]), "segments is [], not a list of segments"),
        (lambda d: d["wind"].pop("settings"), "wind.settings is missing"),
        (lambda d: d.update(start_utc="tonight"), "start_utc is 'tonight', not a UTC time"),
        (lambda d: d.update(drone_count=2.5), "drone_count is 2.5, not a whole number"),
    ],
)
def test_read_report_checks_version_and_fields(tmp_path: Path, change: Any, words: str) -> None:
    data = _report_json()
    change(data)
    path = tmp_path / "report.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ShowgenError, match=re.escape(words)):
        report.read_report(path)
    path.write_text("{")
    with pytest.raises(ShowgenError, match="not valid JSON"):
        report.read_report(path)
    with pytest.raises(ShowgenError, match="not found"):
        report.read_report(tmp_path / "absent.json")
