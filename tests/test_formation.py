"""The formation stage: edge operators, the sampler, placement, spares, bad input, files."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from showgen import formation as F
from showgen.config import load_show
from showgen.errors import ShowgenError
from showgen.model import EDGE_OPERATORS

REPO = Path(__file__).resolve().parents[1]
SMALL = REPO / "tests" / "shows" / "small.yaml"
IMAGES = REPO / "shows" / "images"


# ---------------------------------------------------------------- helpers


def min_pairwise(points: np.ndarray) -> float:
    if len(points) < 2:
        return math.inf
    return float(cKDTree(points).query(points, k=2)[0][:, 1].min())


def drawn_shape(size: int = 200) -> np.ndarray:
    """A red ring, a green square and a blue line on black (BGR)."""
    img = np.zeros((size, size, 3), np.uint8)
    cv2.circle(img, (size // 3, size // 3), size // 5, (40, 40, 230), 3)
    cv2.rectangle(img, (size // 2, size // 2), (size - 20, size - 20), (60, 220, 60), -1)
    cv2.line(img, (10, size - 10), (size // 2, size - 60), (255, 160, 40), 3)
    return img


def small_doc() -> dict[str, Any]:
    doc = yaml.safe_load(SMALL.read_text())
    for d in doc["displays"]:
        d["image"] = str(IMAGES / Path(d["image"]).name)
    return doc


def write_show(tmp_path: Path, doc: dict[str, Any], name: str = "show.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def show_from(tmp_path: Path, edit=None):
    doc = small_doc()
    if edit is not None:
        edit(doc)
    return load_show(write_show(tmp_path, doc))


# ---------------------------------------------------------------- edge operators


@pytest.mark.parametrize("op", EDGE_OPERATORS)
def test_each_operator_finds_the_drawn_shape_and_nothing_on_blank(op: str) -> None:
    grey = cv2.cvtColor(drawn_shape(), cv2.COLOR_BGR2GRAY)
    maps = F.edge_maps(grey)
    edge = maps[op]
    assert edge.dtype == bool and edge.shape == grey.shape
    assert edge.sum() > 300  # the ring alone is ~2 pi 40 = 250 px of outline
    # edges lie on the drawing, not in the empty corner far from every stroke
    assert not edge[5:25, 170:195].any()
    # every operator marks the ring's outline: its pixels near radius 40 about (66, 66)
    yy, xx = np.nonzero(edge)
    r = np.hypot(xx - 66, yy - 66)
    assert ((r > 35) & (r < 46)).sum() > 150
    blank = F.edge_maps(np.zeros((120, 160), np.uint8))
    assert not blank[op].any()
    flat = F.edge_maps(np.full((120, 160), 200, np.uint8))
    assert not flat[op].any()


def test_operators_differ_and_thresholds_matter() -> None:
    grey = cv2.cvtColor(drawn_shape(), cv2.COLOR_BGR2GRAY)
    counts = {k: int(v.sum()) for k, v in F.edge_maps(grey).items()}
    assert len(set(counts.values())) > 2  # five operators, not one count five times
    # a step of 10 grey levels is below the gradient threshold (20); 40 is above
    faint = np.zeros((60, 60), np.uint8)
    faint[:, 30:] = 10
    strong = np.zeros((60, 60), np.uint8)
    strong[:, 30:] = 40
    for op in EDGE_OPERATORS:
        assert not F.edge_maps(faint)[op].any()
        assert F.edge_maps(strong)[op][:, 28:32].any(axis=1).all()


def test_auto_operator_rule_is_recorded_with_numbers() -> None:
    grey = cv2.cvtColor(cv2.imread(str(IMAGES / "dragon.png")), cv2.COLOR_BGR2GRAY)
    maps = F.edge_maps(grey)
    op, rule = F.choose_operator(maps)
    assert op in EDGE_OPERATORS
    assert rule.startswith("auto:")
    for name in EDGE_OPERATORS:
        assert name in rule
    # the rule's own figures: coverage and pixels per operator; the choice follows them
    figures = {
        m[0]: (float(m[1]), int(m[2])) for m in re.findall(r"(\w+) ([\d.]+)%/(\d+) px", rule)
    }
    assert set(figures) == set(EDGE_OPERATORS)
    counts = {k: int(v.sum()) for k, v in maps.items()}
    assert all(figures[k][1] == counts[k] for k in EDGE_OPERATORS)
    covering = [k for k in EDGE_OPERATORS if figures[k][0] >= 97.0]
    assert op == min(covering, key=lambda k: counts[k])
    # a thick-lined operator alone cannot win when a thin one covers as well: drop canny
    # and laplacian (the thinnest here) and the choice moves to another operator
    rest = {k: v for k, v in maps.items() if k not in ("canny", "laplacian")}
    rest.update(canny=np.zeros_like(maps["canny"]), laplacian=np.zeros_like(maps["canny"]))
    op2, _ = F.choose_operator(rest)
    assert op2 in ("sobel", "roberts", "prewitt") and op2 != op


# ---------------------------------------------------------------- the sampler


paths_strategy = st.lists(
    st.lists(st.tuples(st.floats(-25, 25), st.floats(-25, 25)), min_size=2, max_size=10),
    min_size=1,
    max_size=5,
)


def densify(poly: list[tuple[float, float]], step: float = 0.25) -> np.ndarray:
    pts = [np.array(poly[0])]
    for a, b in zip(poly[:-1], poly[1:], strict=True):
        a, b = np.array(a), np.array(b)
        k = max(1, int(np.linalg.norm(b - a) / step))
        pts.extend(a + (b - a) * (i / k) for i in range(1, k + 1))
    return np.array(pts)


@settings(max_examples=40, deadline=None)
@given(paths_strategy, st.floats(0.5, 8.0))
def test_walk_never_places_two_points_closer_than_the_spacing(polys, spacing) -> None:
    paths = [densify(p) for p in polys]
    pts = F.walk_sample(paths, spacing)
    assert len(pts) >= 1
    assert min_pairwise(pts) >= spacing - 1e-9
    # and it is a net: every path point is within the spacing of a kept point
    allp = np.concatenate(paths)
    d, _ = cKDTree(pts).query(allp)
    assert d.max() < spacing + 1e-9


@settings(max_examples=30, deadline=None)
@given(paths_strategy, st.floats(0.5, 4.0), st.integers(1, 60))
def test_sample_points_gives_exactly_n_at_or_above_the_spacing(polys, spacing, n) -> None:
    paths = [densify(p) for p in polys]
    cap = len(F.walk_sample(paths, spacing))
    if n > cap:
        with pytest.raises(ValueError):
            F.sample_points(paths, n, spacing)
        return
    pts, used = F.sample_points(paths, n, spacing)
    assert len(pts) == n
    assert used >= spacing
    assert min_pairwise(pts) >= spacing - 1e-9


def test_sampler_spreads_evenly_where_linspace_clusters() -> None:
    """The paper's linspace over pixel indices against the walk, on a ring 80 m across."""
    img = np.zeros((400, 400), np.uint8)
    cv2.circle(img, (200, 200), 160, 255, 3)
    edge = F.edge_maps(img)["canny"]
    scale = 0.25  # m/px: the ring is 80 m across, ~250 m of outline (two edges)
    paths = [p * scale for p in F.edge_contours_px(edge)]
    spacing = 2.13
    ours, _ = F.sample_points(paths, 100, spacing)
    lin = F.linspace_sample(edge, 100) * scale
    edge_xy = (np.stack(np.nonzero(edge)[::-1], axis=1) + 0.5) * scale
    s_ours = F.nn_stats(ours, edge_xy)
    s_lin = F.nn_stats(lin, edge_xy)
    print(f"walk: {s_ours}\nlinspace: {s_lin}")
    assert s_ours["nn_min_m"] >= spacing
    assert s_lin["nn_min_m"] < spacing  # linspace puts neighbours pixels apart
    assert s_ours["nn_cv"] < 0.2 < s_lin["nn_cv"]
    assert s_ours["cover_max_m"] < s_lin["cover_max_m"]
    # 100 points on a ~251 m circle: the walk's spacing is close to even, 2.5 m
    assert 2.3 < s_ours["nn_mean_m"] < 2.7


# ---------------------------------------------------------------- geometry


def test_eye_angle_formula_against_a_hand_computed_value() -> None:
    # tan(12.5 deg) = 0.2216947; 66.5 / (2 * 0.2216947) = 149.98 m
    assert F.viewing_distance_m(66.5, 25.0) == pytest.approx(149.98, abs=0.01)
    assert F.max_extent_m(150.0, 25.0) == pytest.approx(66.51, abs=0.01)
    # 120 m at 25 deg: the default show's audience distance
    assert F.viewing_distance_m(120.0, 25.0) == pytest.approx(270.64, abs=0.01)


def test_audience_axes() -> None:
    fwd, right = F.audience_axes(0.0)
    assert np.allclose(fwd, [0, 1, 0]) and np.allclose(right, [1, 0, 0])
    fwd, right = F.audience_axes(90.0)  # facing east: right is south
    assert np.allclose(fwd, [1, 0, 0]) and np.allclose(right, [0, -1, 0])


def _one_display(doc: dict[str, Any], image: Path, **fields: Any) -> None:
    d = dict(doc["displays"][0])
    d.update(image=str(image), **fields)
    doc["displays"] = [d]


def test_vertical_display_faces_the_audience(tmp_path: Path) -> None:
    # an "L": a vertical bar on the left and a foot to the right at the bottom
    img = np.zeros((200, 200, 3), np.uint8)
    cv2.line(img, (40, 20), (40, 180), (0, 0, 255), 3)
    cv2.line(img, (40, 180), (180, 180), (0, 255, 0), 3)
    cv2.imwrite(str(tmp_path / "l.png"), img)

    def edit(doc):
        _one_display(doc, tmp_path / "l.png", size_m=40, base_altitude_m=10)

    show = show_from(tmp_path, edit)
    (df,) = F.build_displays(show)
    pos = df.formation.positions
    assert df.plane == "vertical" and df.altitude_m is None
    assert df.distance_m == pytest.approx(F.viewing_distance_m(40, 25))
    assert np.allclose(pos[:, 1], 0.0)  # heading 0: the plane x-z through the origin
    assert pos[:, 2].min() >= 10.0 and pos[:, 2].max() <= 50.0
    # the bar (red) is on the audience's left (west), the foot (green) runs east at the bottom
    red = df.formation.colors[:, 0] > 200
    green = df.formation.colors[:, 1] > 200
    assert red.any() and green.any()
    assert pos[red, 0].mean() < pos[green, 0].mean()
    assert pos[red, 2].max() > pos[green, 2].max() + 20  # image up is +z
    assert pos[green, 2].mean() < 20


def test_heading_rotates_the_vertical_plane(tmp_path: Path) -> None:
    def edit(doc):
        doc["site"]["heading_deg"] = 90.0  # the audience looks east
        doc["displays"] = doc["displays"][:1]

    (df,) = F.build_displays(show_from(tmp_path, edit))
    pos = df.formation.positions
    assert np.allclose(pos[:, 0], 0.0)  # the plane y-z through the origin
    assert np.ptp(pos[:, 1]) > 15


def test_horizontal_display_at_the_eye_angle_altitude(tmp_path: Path) -> None:
    img = np.zeros((200, 200, 3), np.uint8)
    cv2.line(img, (100, 10), (100, 100), (0, 0, 255), 3)  # red in the upper half (far)
    cv2.line(img, (20, 180), (180, 180), (255, 0, 0), 3)  # blue at the bottom (near)
    cv2.imwrite(str(tmp_path / "t.png"), img)

    def edit(doc):
        _one_display(doc, tmp_path / "t.png", size_m=40, plane="horizontal")

    (df,) = F.build_displays(show_from(tmp_path, edit))
    pos = df.formation.positions
    h = F.viewing_distance_m(40, 25)
    assert df.altitude_m == pytest.approx(h) and df.distance_m is None
    assert np.allclose(pos[df.formation.lit, 2], h)
    red = df.formation.colors[:, 0] > 200
    blue = df.formation.colors[:, 2] > 200
    assert pos[red, 1].min() > pos[blue, 1].max()  # image up points along the heading (north)
    assert "ceiling 150 m at 25° holds a horizontal display of at most 66.5 m" in df.binding_limit


# ---------------------------------------------------------------- N and spare drones


def test_auto_n_is_the_smallest_capacity_over_displays(tmp_path: Path) -> None:
    def edit(doc):
        doc["fleet"]["count"] = "auto"
        doc["launch"].update(rows=20, cols=20)

    show = show_from(tmp_path, edit)
    assert show.fleet.count is None
    dfs = F.build_displays(show)
    n = min(df.capacity for df in dfs)
    assert n < 400
    low = min(dfs, key=lambda df: df.capacity).formation.name
    assert dfs[0].fleet_rule.startswith(f"auto: display {low!r} holds {n} points at 2.13 m")
    for df in dfs:
        assert len(df.formation.positions) == n
        assert df.point_count == n
        assert df.formation.lit.all()
        assert df.min_pairwise_distance_m >= show.formation_spacing_m - 1e-9


def test_auto_n_is_capped_at_the_launch_grid(tmp_path: Path) -> None:
    def edit(doc):
        doc["fleet"]["count"] = "auto"
        doc["launch"].update(rows=3, cols=4)

    dfs = F.build_displays(show_from(tmp_path, edit))
    assert all(len(df.formation.positions) == 12 for df in dfs)
    assert "capped at the launch grid's 12 slots" in dfs[0].fleet_rule
    assert all(df.capacity > 12 for df in dfs)


def test_spare_drones_park_lights_off_behind_the_picture(tmp_path: Path) -> None:
    def edit(doc):
        doc["displays"][1]["points"] = 8
        doc["displays"] = doc["displays"][:2]

    show = show_from(tmp_path, edit)
    dfs = F.build_displays(show)
    df = dfs[1]
    f = df.formation
    assert len(f.positions) == 20 and df.point_count == 8
    assert f.lit.sum() == 8 and not f.lit[8:].any()
    assert (f.colors[~f.lit] == 0).all()
    spacing = show.formation_spacing_m
    assert min_pairwise(f.positions) >= spacing - 1e-9  # distinct and spaced
    assert df.min_pairwise_distance_m >= spacing - 1e-9
    # behind the picture: away from an audience that looks north, lit points on y = 0
    assert np.allclose(f.positions[f.lit, 1], 0.0)
    assert (f.positions[~f.lit, 1] >= spacing).all()
    # the other display lights every drone
    assert dfs[0].formation.lit.all()


def test_spare_drones_of_a_horizontal_display_park_beyond_its_far_edge(tmp_path: Path) -> None:
    def edit(doc):
        _one_display(doc, IMAGES / "firework.png", plane="horizontal", size_m=24, points=5)

    show = show_from(tmp_path, edit)
    (df,) = F.build_displays(show)
    f = df.formation
    assert f.lit.sum() == 5
    assert min_pairwise(f.positions) >= show.formation_spacing_m - 1e-9
    assert (f.positions[~f.lit, 1] > f.positions[f.lit, 1].max()).all()
    assert np.allclose(f.positions[:, 2], df.altitude_m)


@pytest.fixture(scope="module")
def small_built(tmp_path_factory):
    return F.build_displays(show_from(tmp_path_factory.mktemp("small")))


def test_colours_come_from_the_image_not_the_black(small_built) -> None:
    for df in small_built:
        lit = df.formation.colors[df.formation.lit]
        assert (lit.max(axis=1) > 100).all()  # each lit point carries a colour of the art
        assert len({tuple(c) for c in lit}) > 2


def test_default_show_builds_within_its_limits() -> None:
    show = load_show(REPO / "show.yaml")
    dfs = F.build_displays(show)
    assert [df.formation.name for df in dfs] == ["dragon", "uestc", "firework"]
    for df in dfs:
        f = df.formation
        assert len(f.positions) == 900 == df.point_count
        assert df.capacity >= 1.05 * 900  # not marginal
        assert df.min_pairwise_distance_m >= show.formation_spacing_m
        assert f.positions[:, 2].max() <= 150.0
        # h = AB / (2 tan 12.5°) with AB = size_m
        assert df.distance_m == pytest.approx(
            show.displays[0].size_m / (2 * math.tan(math.radians(12.5))), abs=0.01
        )
        assert df.operator in EDGE_OPERATORS and df.operator_rule.startswith("auto:")
        assert set(df.edge_pixel_counts) == set(EDGE_OPERATORS)
        assert df.nn_spread["nn_min_m"] >= show.formation_spacing_m
        assert df.nn_spread["linspace_nn_min_m"] < df.nn_spread["nn_min_m"]
        assert "ceiling 150 m" in df.binding_limit


# ---------------------------------------------------------------- bad input


def _error(tmp_path: Path, edit, keep: int | None = None) -> str:
    """The ShowgenError message of a show edited so; ``keep``: that display only (faster)."""

    def edit_keep(doc):
        edit(doc)
        if keep is not None:
            doc["displays"] = [doc["displays"][keep]]

    with pytest.raises(ShowgenError) as info:
        F.build_displays(show_from(tmp_path, edit_keep))
    return str(info.value)


def test_missing_image_names_the_display_and_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope.png"
    msg = _error(tmp_path, lambda d: d["displays"][1].update(image=str(missing)), keep=1)
    assert "'uestc'" in msg and str(missing) in msg and "does not exist" in msg


def test_unreadable_image_names_the_display_and_path(tmp_path: Path) -> None:
    bad = tmp_path / "bad.png"
    bad.write_text("not a png")
    msg = _error(tmp_path, lambda d: d["displays"][2].update(image=str(bad)), keep=2)
    assert "'firework'" in msg and str(bad) in msg and "cannot be read" in msg


def test_image_without_edges(tmp_path: Path) -> None:
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((100, 100, 3), 30, np.uint8))
    msg = _error(tmp_path, lambda d: d["displays"][0].update(image=str(blank)), keep=0)
    assert "'dragon'" in msg and "no edges" in msg


def test_fleet_larger_than_the_display_holds(tmp_path: Path) -> None:
    def edit(doc):
        doc["fleet"]["count"] = 200
        doc["launch"].update(rows=10, cols=20)

    msg = _error(tmp_path, edit, keep=1)
    assert "hold only" in msg and "200" in msg and "2.13" in msg
    assert "size_m" in msg and "formation.spacing_m" in msg and "fleet.count" in msg


def test_horizontal_display_above_the_ceiling(tmp_path: Path) -> None:
    def edit(doc):
        doc["displays"][0].update(plane="horizontal", size_m=80)

    msg = _error(tmp_path, edit, keep=0)
    assert "'dragon'" in msg and "max_altitude_m 150" in msg and "66.5 m" in msg
    assert "180.4" in msg  # h = 80 / (2 tan 12.5 deg)


def test_vertical_display_above_the_ceiling(tmp_path: Path) -> None:
    msg = _error(tmp_path, lambda d: d["displays"][2].update(base_altitude_m=130), keep=2)
    assert "'firework'" in msg and "130 + 24.0 = 154.0 m" in msg and "max_altitude_m 150" in msg


def test_display_outside_the_geofence(tmp_path: Path) -> None:
    msg = _error(tmp_path, lambda d: d["limits"]["geofence"].update(box_m=16), keep=0)
    assert "outside the geofence" in msg and "'dragon'" in msg


def test_points_above_the_fleet(tmp_path: Path) -> None:
    msg = _error(tmp_path, lambda d: d["displays"][0].update(points=21), keep=0)
    assert "points 21" in msg and "20 drones" in msg


# ---------------------------------------------------------------- the formation files


def test_write_and_read_formations(tmp_path: Path, small_built) -> None:
    dfs = small_built
    out = tmp_path / "out"
    F.write_formations(out, dfs)
    for df in dfs:
        path = out / f"formation_{df.formation.name}.json"
        doc = json.loads(path.read_text())
        assert doc["version"] == F.FORMATION_FORMAT_VERSION
        assert doc["operator"] == df.operator and len(doc["positions_m"]) == 20
        back = F.read_formation(path)
        assert back.name == df.formation.name
        assert np.allclose(back.positions, df.formation.positions, atol=1e-6)
        assert (back.colors == df.formation.colors).all()
        assert (back.lit == df.formation.lit).all()
    path = out / "formation_dragon.json"
    doc = json.loads(path.read_text())
    doc["version"] = 99
    path.write_text(json.dumps(doc))
    with pytest.raises(ShowgenError, match="version 99"):
        F.read_formation(path)
    doc["version"] = F.FORMATION_FORMAT_VERSION
    doc["lit"] = doc["lit"][:-1]
    path.write_text(json.dumps(doc))
    with pytest.raises(ShowgenError, match="one entry per slot"):
        F.read_formation(path)
    with pytest.raises(ShowgenError, match="no such formation file"):
        F.read_formation(out / "missing.json")


# ---------------------------------------------------------------- through the CLI


def _cli(argv: list[str], capsys) -> tuple[int, str]:
    from showgen import cli

    rc = cli.main(argv)
    return rc, capsys.readouterr().err


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda d: d["displays"][1].update(image="/nonexistent/x.png"), "does not exist"),
        (lambda d: d["displays"][0].update(plane="horizontal", size_m=80), "max_altitude_m"),
        (
            lambda d: (d["fleet"].update(count=200), d["launch"].update(rows=10, cols=20)),
            "hold only",
        ),
    ],
)
def test_cli_build_reports_formation_errors_in_one_line(
    tmp_path: Path, capsys, edit, words
) -> None:
    pytest.importorskip("showgen.wind")  # cli build imports every stage first
    doc = small_doc()
    edit(doc)
    doc["output"] = "out"
    path = write_show(tmp_path, doc)
    rc, err = _cli(["build", str(path), "--quiet"], capsys)
    assert rc == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err
    assert words in lines[0] and lines[0].startswith("showgen build: error:")
    out = tmp_path / "out"
    assert not out.exists() or not any(out.iterdir())
