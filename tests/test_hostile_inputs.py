"""Hostile input, as an operator might give it by mistake: one line naming the cause and the
fix, exit 2, no traceback, nothing written, and the work bounded before it starts."""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import pytest

from showgen import cli

REPO = Path(__file__).resolve().parents[1]
SMALL = REPO / "tests" / "shows" / "small.yaml"


def small_text(out: Path) -> str:
    text = SMALL.read_text().replace("../../shows/images/", f"{REPO}/shows/images/")
    return text.replace("output: ../../missions", f"output: {out}")


def edited(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def run(capsys, *argv: str) -> tuple[int, list[str], str]:
    rc = cli.main(list(argv))
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.splitlines() if ln.strip()]
    return rc, lines, cap.out


def one_error(capsys, *argv: str, words: tuple[str, ...] = ()) -> str:
    rc, lines, _ = run(capsys, *argv)
    assert rc == 2, lines
    errors = [ln for ln in lines if "error:" in ln]
    assert len(errors) == 1 and "Traceback" not in "\n".join(lines), lines
    for w in words:
        assert w in errors[0], (w, errors[0])
    return errors[0]


def show_file(tmp_path: Path, old: str | None = None, new: str | None = None) -> Path:
    out = tmp_path / "out"
    text = small_text(out)
    if old is not None:
        text = edited(text, old, new or "")
    path = tmp_path / "show.yaml"
    path.write_text(text)
    return path


# (old, new, words the one line must hold)
CASES = [
    ("version: 1", "version: true", ("version", "must be 1")),
    ("rows: 4", "rows: " + "9" * 400, ("launch.rows", "400-digit")),
    ("max_speed_h_ms: 10.0", "max_speed_h_ms: " + "7" * 400, ("max_speed_h_ms", "400-digit")),
    ("rows: 4", "rows: " + "9" * 5000, ("cannot be read", "ordinary size")),
    ("max_speed_v_ms: 2.0", "max_speed_v_ms: 0.0001", ("limits.max_speed_v_ms", ">= 0.1")),
    ("max_speed_h_ms: 10.0", "max_speed_h_ms: 1e6", ("limits.max_speed_h_ms", "<= 30")),
    ("max_accel_ms2: 4.0", "max_accel_ms2: 1e-6", ("limits.max_accel_ms2", ">= 0.1")),
    ("sample_s: 0.5", "sample_s: 1e-5", ("choreography.sample_s", ">= 0.01")),
    ("max_speed_h_ms: 10.0", "max_speed_h_ms: .nan", ("max_speed_h_ms",)),
    ("max_speed_h_ms: 10.0", "max_speed_h_ms: true", ("max_speed_h_ms", "True")),
    ("rows: 4", "rows: 4\n  rows: 5", ("launch.rows", "given twice", "lines 18 and 19")),
    (
        'start_utc: "2026-12-31T20:00:00Z"',
        'start_utc: "2026-12-31T21:00:00+01:00"',
        ("not in UTC",),
    ),
    ('start_utc: "2026-12-31T20:00:00Z"', 'start_utc: "2026-12-31T20:00:00"', ("no UTC offset",)),
    ('start_utc: "2026-12-31T20:00:00Z"', "start_utc: 2026-12-31 20:00:00", ("no UTC offset",)),
    ('start_utc: "2026-12-31T20:00:00Z"', 'start_utc: "2020-01-01T00:00:00Z"', ("in the past",)),
    ("lights: {mode: off}", "lights: {mode: servo, pwm_min: 2000, pwm_max: 1000}", ("pwm_min",)),
    ("lights: {mode: off}", "lights: {mode: servo, servo_channels: [9, 9, 9]}", ("two colours",)),
    (
        "geofence: {box_m: 400.0, min_altitude_m: 0.0}",
        "geofence: {polygon_en_m: [[0, 0], [.nan, 0], [0, 100]]}",
        ("polygon_en_m", "finite"),
    ),
    (
        "geofence: {box_m: 400.0, min_altitude_m: 0.0}",
        "geofence: {polygon_en_m: [[0, 0], [50, 0], [100, 0]]}",
        ("polygon_en_m", "on a line"),
    ),
    ("name: small-show", "name: small-show\nname: other", ("name", "given twice")),
    ("name: small-show", "name: " + "x" * 300, ("name", "at most 100")),
    ("count: 20 ", "count: -1 ", ("fleet.count", ">= 1")),
    ("hold_s: 10\n  - name: uestc", "hold_s: 1e308\n  - name: uestc", ("hold_s", "<= 3600")),
    ("seed: 0}", "seed: 99999999999999999}", ("wind.seed",)),
    ("runs: 3,", "runs: 100000,", ("wind.runs",)),
    ("flight_time_s: 1200}", "flight_time_s: -5}", ("flight_time_s",)),
    ("report: {enabled: true", "report: {enabled: 1", ("report.enabled", "true or false")),
    ("output: ", "output: [1, 2]\nx: ", ("output",)),
]


@pytest.mark.parametrize("old,new,words", CASES, ids=[c[2][0] + ":" + c[1][:20] for c in CASES])
def test_bad_show_yaml_is_one_line(tmp_path: Path, capsys, old: str, new: str, words) -> None:
    if old == "output: ":
        path = show_file(tmp_path)
        path.write_text(path.read_text().replace(f"output: {tmp_path / 'out'}", "output: [1, 2]"))
        words = ("output",)
    else:
        path = show_file(tmp_path, old, new)
    one_error(capsys, "validate", str(path), "--quiet", words=words)
    one_error(capsys, "build", str(path), "--quiet", words=words)
    assert not (tmp_path / "out").exists()


def test_yaml_bombs_are_refused_quickly(tmp_path: Path, capsys) -> None:
    bomb = 'a: &a ["x","x","x","x","x","x","x","x","x","x"]\n'
    for i in range(1, 9):
        bomb += f"{chr(97 + i)}: &{chr(97 + i)} [" + ",".join([f"*{chr(96 + i)}"] * 10) + "]\n"
    path = tmp_path / "bomb.yaml"
    path.write_text(bomb)
    one_error(capsys, "validate", str(path), words=("more than", "aliases"))
    path.write_text("a: " + "[" * 5000 + "]" * 5000 + "\n")
    one_error(capsys, "validate", str(path))
    path.write_text("version: 1\nname: [unclosed\n")
    msg = one_error(capsys, "validate", str(path), words=("not valid YAML",))
    assert f"{path}:" in msg


def test_show_yaml_that_is_not_a_file(tmp_path: Path, capsys) -> None:
    one_error(capsys, "validate", str(tmp_path), words=("not a regular file",))
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    one_error(capsys, "validate", str(fifo), words=("not a regular file",))
    one_error(capsys, "validate", str(tmp_path / "x\x01.yaml"), words=("no such file",))


@pytest.mark.slow
def test_past_start_is_allowed_with_the_flag_and_said(tmp_path: Path, capsys) -> None:
    path = show_file(
        tmp_path, 'start_utc: "2026-12-31T20:00:00Z"', 'start_utc: "2021-06-01T20:00:00Z"'
    )
    rc, lines, out = run(capsys, "validate", str(path), "--quiet", "--allow-past-start")
    assert rc == 0 or (rc == 2 and "UNSAFE" in out), lines  # planned, whatever the verdict
    assert not any("error:" in ln for ln in lines), lines
    assert any("--allow-past-start" in ln and "in the past" in ln for ln in lines), lines


def _png_header(path: Path, w: int, h: int) -> None:
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    chunk = struct.pack(">I", 13) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    end = struct.pack(">I", 0) + b"IEND" + struct.pack(">I", zlib.crc32(b"IEND"))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk + end)


def test_a_huge_image_is_refused_from_its_header(tmp_path: Path, capsys) -> None:
    img = tmp_path / "huge.png"
    _png_header(img, 20000, 20000)
    path = show_file(
        tmp_path,
        "image: ../../shows/images/dragon.png".replace(
            "../../shows/images/", f"{REPO}/shows/images/"
        ),
        f"image: {img}",
    )
    one_error(capsys, "validate", str(path), "--quiet", words=("20000 x 20000", "Mpx"))


def test_a_corrupt_png_is_one_line_with_libpng_words(tmp_path: Path, capfd) -> None:
    data = bytearray((REPO / "shows/images/dragon.png").read_bytes())
    data[200:260] = b"x" * 60
    img = tmp_path / "bad.png"
    img.write_bytes(bytes(data))
    path = show_file(tmp_path, f"image: {REPO}/shows/images/dragon.png", f"image: {img}")
    rc = cli.main(["validate", str(path), "--quiet"])
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, lines
    assert "libpng" in lines[0] and "cannot be decoded" in lines[0]


def default_show(tmp_path: Path) -> str:
    text = (REPO / "show.yaml").read_text().replace("shows/images/", f"{REPO}/shows/images/")
    return text.replace("output: missions", f"output: {tmp_path / 'out'}")


def test_memory_budget_refuses_with_numbers_and_the_key(tmp_path: Path, capsys) -> None:
    path = tmp_path / "show.yaml"
    path.write_text(edited(default_show(tmp_path), "sample_s: 0.5", "sample_s: 0.01"))
    msg = one_error(
        capsys,
        "validate",
        str(path),
        "--quiet",
        "--memory-budget",
        "1G",
        words=("memory budget", "choreography.sample_s", "keyframes", "900 drones"),
    )
    assert "--memory-budget" in msg or "SHOWGEN_MEMORY_BUDGET=1G" in msg
    one_error(capsys, "validate", str(path), "--memory-budget", "lots", words=("memory budget",))
    assert "SHOWGEN_MEMORY_BUDGET" not in os.environ or os.environ["SHOWGEN_MEMORY_BUDGET"] != "1G"


def test_slowest_physical_show_is_bounded(tmp_path: Path, capsys, monkeypatch) -> None:
    """The slowest speeds and finest keyframes the bounds allow, on 900 drones: refused from
    the estimate, with the numbers, before planning."""
    text = edited(default_show(tmp_path), "max_speed_v_ms: 2.0", "max_speed_v_ms: 0.1")
    text = edited(text, "max_speed_h_ms: 10.0", "max_speed_h_ms: 0.1")
    text = edited(text, "sample_s: 0.5", "sample_s: 0.01")
    path = tmp_path / "show.yaml"
    path.write_text(text)
    monkeypatch.setenv("SHOWGEN_MEMORY_BUDGET", "4G")
    one_error(capsys, "validate", str(path), "--quiet", words=("memory budget", "sample_s"))


@pytest.mark.slow
def test_show_longer_than_the_batteries(tmp_path: Path, capsys) -> None:
    path = show_file(tmp_path, "flight_time_s: 1200}", "flight_time_s: 40}")
    one_error(capsys, "build", str(path), "--quiet", words=("flight_time_s", "--force"))
    assert not (tmp_path / "out").exists()
    rc, lines, out = run(capsys, "build", str(path), "--quiet", "--force")
    assert rc == 0, lines
    assert any("do not hold" in ln for ln in lines), lines
    assert "do not hold" in out
    memo = (tmp_path / "out" / "small-show" / "report" / "memo.md").read_text()
    assert "Do not hold" in memo


def test_output_paths_checked_before_any_work(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "small-show").write_text("precious")
    path = show_file(tmp_path)
    one_error(capsys, "build", str(path), "--quiet", words=("not a folder", "does not move it"))
    assert (out / "small-show").read_text() == "precious"
    assert sorted(p.name for p in out.iterdir()) == ["small-show"]
    # output folder itself a file
    text = path.read_text().replace(f"output: {out}", f"output: {out / 'small-show'}")
    path.write_text(text)
    one_error(capsys, "build", str(path), "--quiet", words=("not a folder",))
    path.write_text(text.replace(f"output: {out / 'small-show'}", "output: /proc/self/nothere"))
    one_error(capsys, "build", str(path), "--quiet", words=("/proc",))


def test_upload_and_rehearse_outputs_checked_first(tmp_path: Path, capsys) -> None:
    one_error(
        capsys,
        "upload",
        str(tmp_path / "nowhere"),
        "--json",
        str(tmp_path),
        words=("--json", "folder"),
    )
    one_error(
        capsys,
        "upload",
        str(tmp_path / "nowhere"),
        "--json",
        "/proc/self/x/out.json",
        words=("/proc/self",),
    )
    one_error(capsys, "upload", str(tmp_path), "--only", "1-99999999999", words=("--only",))
    f = tmp_path / "file"
    f.write_text("x")
    one_error(capsys, "rehearse", str(SMALL), "--out", str(f), words=("--out", "not a folder"))


def test_argparse_errors_are_one_line(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["validate", "x.yaml", "--runs", "1e9"])
    assert info.value.code == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--runs" in lines[0]
