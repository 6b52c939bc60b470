"""Bad show.yaml input: one clear ConfigError naming the key, the line and what is allowed."""

from __future__ import annotations

from pathlib import Path

import pytest

from showgen.config import load_show
from showgen.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
SMALL = REPO / "tests" / "shows" / "small.yaml"


def small_text() -> str:
    return SMALL.read_text().replace("../../shows/images/", f"{REPO}/shows/images/")


def line_of(text: str, needle: str) -> int:
    """1-based line of the one line that contains needle ("2#needle": of the second)."""
    which = 0
    if "#" in needle:
        k, needle = needle.split("#", 1)
        which = int(k) - 1
    hits = [i + 1 for i, ln in enumerate(text.splitlines()) if needle in ln]
    assert len(hits) == (which + 1 if which else 1), (needle, hits)
    return hits[which]


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "show.yaml"
    path.write_text(text)
    return path


def edited(old: str, new: str) -> str:
    text = small_text()
    assert text.count(old) == 1, old
    return text.replace(old, new)


def test_small_show_loads() -> None:
    show = load_show(SMALL)
    assert show.fleet.count == 20 and len(show.displays) == 3
    assert all(d.image.is_file() for d in show.displays)
    assert show.formation_spacing_m == pytest.approx(2.13)


# (old text, new text, key path in the message, words in the message, line needle)
CASES = [
    (
        "max_speed_h_ms: 10.0",
        "max_speed_h_ms: fast",
        "limits.max_speed_h_ms",
        "must be a number",
        "fast",
    ),
    (
        "min_separation_m: 1.5 ",
        "min_separation_m: 0 ",
        "limits.min_separation_m",
        "> 0",
        "min_separation_m: 0",
    ),
    (
        "max_accel_ms2: 4.0",
        "max_acel_ms2: 4.0",
        "limits.max_acel_ms2",
        "unknown key; allowed here",
        "max_acel_ms2",
    ),
    ("rows: 4", "rows: 4.5", "launch.rows", "whole number", "rows: 4.5"),
    ("count: 20 ", "count: 21 ", "fleet.count", "do not fit a 4 x 5 launch grid", "count: 21"),
    ("count: 20 ", "count: many ", "fleet.count", "whole number", "count: many"),
    (
        "firmware: ardupilot",
        "firmware: betaflight",
        "fleet.firmware",
        "one of: ardupilot, px4",
        "betaflight",
    ),
    (
        "spacing_m: 2.13 ",
        "spacing_m: 1.2 ",
        "formation.spacing_m",
        "at least limits.min_separation_m",
        "spacing_m: 1.2",
    ),
    (
        "    operator: auto\n    plane: vertical\n    viewing_angle_deg: 25\n    size_m: 24\n    base_altitude_m: 10\n    hold_s: 10\n  - name: uestc",
        "    operator: sobol\n    plane: vertical\n    viewing_angle_deg: 25\n    size_m: 24\n    base_altitude_m: 10\n    hold_s: 10\n  - name: uestc",
        "displays[0].operator",
        "sobel, roberts, prewitt, laplacian, canny, auto",
        "sobol",
    ),
    (
        "name: uestc\n",
        "name: dragon\n",
        "displays[1].name",
        "duplicate display name",
        "2#name: dragon",
    ),
    ("name: small-show", "name: small show", "name", "letters, digits", "name: small show"),
    ("version: 1", "version: 2", "version", "must be 1", "version: 2"),
    (
        'start_utc: "2026-12-31T20:00:00Z"',
        'start_utc: "tomorrow"',
        "timing.start_utc",
        "ISO 8601",
        "tomorrow",
    ),
    (
        'start_utc: "2026-12-31T20:00:00Z"',
        'start_utc: "2026-12-31T20:00:00.5Z"',
        "timing.start_utc",
        "whole second",
        "00.5Z",
    ),
    ("heading_deg: 0.0", "heading_deg: 360", "site.heading_deg", "< 360", "heading_deg: 360"),
    (
        "geofence: {box_m: 400.0, min_altitude_m: 0.0}",
        "geofence: {box_m: 400.0, polygon_en_m: [[0, 0], [1, 0], [0, 1]]}",
        "limits.geofence",
        "not both",
        "polygon_en_m",
    ),
    (
        "geofence: {box_m: 400.0, min_altitude_m: 0.0}",
        "geofence: {polygon_en_m: [[0, 0], [1, 0]]}",
        "limits.geofence.polygon_en_m",
        "at least 3",
        "polygon_en_m",
    ),
]


@pytest.mark.parametrize(
    "old, new, key, words, needle", CASES, ids=[c[2] + ":" + c[3][:12] for c in CASES]
)
def test_bad_value_names_key_line_and_what_is_allowed(
    tmp_path: Path, old: str, new: str, key: str, words: str, needle: str
) -> None:
    text = edited(old, new)
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_show(path)
    msg = str(info.value)
    assert f"{path}:{line_of(text, needle)}: {key}:" in msg, msg
    assert words in msg, msg
    assert "\n" not in msg


def test_size_and_pixel_scale_together(tmp_path: Path) -> None:
    text = edited(
        "    size_m: 24\n    base_altitude_m: 10\n    hold_s: 10\n  - name: uestc",
        "    size_m: 24\n    pixel_scale_m: 0.1\n    base_altitude_m: 10\n    hold_s: 10\n  - name: uestc",
    )
    with pytest.raises(
        ConfigError, match=r"displays\[0\].*exactly one of size_m .* or pixel_scale_m"
    ):
        load_show(write(tmp_path, text))


def test_points_must_be_positive(tmp_path: Path) -> None:
    text = edited(
        "    hold_s: 10\n  - name: uestc", "    hold_s: 10\n    points: 0\n  - name: uestc"
    )
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_show(path)
    assert (
        f"{path}:{line_of(text, 'points: 0')}: displays[0].points: must be a whole number >= 1"
        in str(info.value)
    )


def test_missing_section_and_empty_displays(tmp_path: Path) -> None:
    text = small_text()
    start = text.index("site:")
    end = text.index("fleet:")
    with pytest.raises(ConfigError, match="site: is missing; add a 'site:' section"):
        load_show(write(tmp_path, text[:start] + text[end:]))
    start = text.index("displays:")
    end = text.index("choreography:")
    with pytest.raises(ConfigError, match=r"displays: must be a list of at least one display"):
        load_show(write(tmp_path, text[:start] + "displays: []\n\n" + text[end:]))


def test_yaml_syntax_error_names_the_line(tmp_path: Path) -> None:
    text = edited("  max_speed_v_ms: 2.0\n", "  max_speed_v_ms: [2.0\n")
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_show(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}:") and "not valid YAML" in msg
    line = int(msg.split(":")[1])
    assert abs(line - line_of(text, "max_speed_v_ms: [2.0")) <= 2


def test_missing_and_unreadable_show_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_show(tmp_path / "nope.yaml")
    bad = tmp_path / "binary.yaml"
    bad.write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(ConfigError, match="cannot be read"):
        load_show(bad)
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="must be a YAML mapping"):
        load_show(top)


@pytest.mark.parametrize("case", [CASES[0], CASES[4], CASES[8]], ids=["type", "grid", "choice"])
def test_cli_reports_a_config_error_in_one_line(tmp_path: Path, capsys, case) -> None:
    from showgen import cli

    old, new, key, words, needle = case
    text = edited(old, new)
    assert text.count("output: ../../missions") == 1
    text = text.replace("output: ../../missions", "output: out")
    path = write(tmp_path, text)
    rc = cli.main(["build", str(path), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("showgen build: error:")
    assert f":{line_of(text, needle)}: {key}:" in lines[0] and words in lines[0]
    assert not (tmp_path / "out").exists()
