"""Mission-set files: QGC WPL 110, QGC .plan, manifest.json, SHA-256 checks, atomic writes."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavwp

from showgen.config import load_show
from showgen.errors import ShowgenError
from showgen.files import export as export_mod
from showgen.files import (
    format_waypoints,
    parse_waypoints,
    read_fence,
    read_manifest,
    read_plan,
    read_waypoints,
    verify_files,
    write_mission_set,
)
from showgen.fsio import staged_folder
from showgen.model import DroneMission, MissionItem

ROOT = Path(__file__).resolve().parents[1]


def _show(dialect: str = "ardupilot", per_net: int = 250):
    show = load_show(ROOT / "show.yaml")
    return dataclasses.replace(
        show,
        mission=dataclasses.replace(show.mission, dialect=dialect),
        fleet=dataclasses.replace(show.fleet, drones_per_network=per_net),
    )


def _items(k: int, dialect: str = "ardupilot") -> tuple[MissionItem, ...]:
    """A small hand-made mission with awkward values: NaN, negative lon, float32 fractions."""
    rows = []
    if dialect == "ardupilot":
        rows.append((0, 16, 0.0, 0.0, 0.0, 0.0, 307503000 + k, 1039306000 - k, 500.123))
    rows += [
        (6, 22, 0.0, 0.0, 0.0, float("nan"), 307503000 + k, 1039306000 - k, 5.0 + k),
        (2, 93, -1.0, 20.0, 0.0, 3.0, 0, 0, 0.0),
        (2, 178, 1.0, 3.7, -1.0, 0.0, 0, 0, 0.0),
        (6, 16, 1.0, 0.0, 0.0, float("nan"), -307503001 - k, -1799999999, 45.678),
        (6, 21, 0.0, 0.0, 0.0, float("nan"), 307503000 + k, 1039306000 - k, 0.0),
    ]
    return tuple(
        MissionItem(
            seq=i,
            frame=f,
            command=c,
            current=1 if i == 0 else 0,
            autocontinue=1,
            param1=float(np.float32(a)),
            param2=float(np.float32(b)),
            param3=float(np.float32(cc)),
            param4=float(np.float32(d)),
            x=x,
            y=y,
            z=float(np.float32(z)),
        )
        for i, (f, c, a, b, cc, d, x, y, z) in enumerate(rows)
    )


def _missions(n: int, per_net: int, dialect: str = "ardupilot") -> tuple[DroneMission, ...]:
    out = []
    for k in range(n):
        d = k + 1
        out.append(
            DroneMission(
                drone_id=d,
                network=(d - 1) // per_net,
                sysid=(d - 1) % per_net + 1,
                waypoints_t=np.array([0.0, 10.0]),
                waypoints=np.array([[k * 3.0, 0.0, 0.0], [k * 3.0, 0.0, 5.0]]),
                items=_items(k, dialect),
            )
        )
    return tuple(out)


def _same(a: MissionItem, b: MissionItem) -> bool:
    for f in dataclasses.fields(MissionItem):
        u, v = getattr(a, f.name), getattr(b, f.name)
        if isinstance(u, float) and math.isnan(u):
            if not (isinstance(v, float) and math.isnan(v)):
                return False
        elif u != v:
            return False
    return True


def test_waypoints_text_round_trips_every_field_and_keeps_7_decimals():
    items = _items(3)
    text = format_waypoints(items)
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110"
    assert all(len(line.split("\t")) == 12 for line in lines[1:])
    assert lines[5].split("\t")[8] == "-30.7503004"
    assert lines[5].split("\t")[9] == "-179.9999999"
    back = parse_waypoints(text)
    assert len(back) == len(items) and all(_same(a, b) for a, b in zip(items, back, strict=True))


def test_waypoints_reader_rejects_bad_header_and_short_lines(tmp_path):
    p = tmp_path / "x.waypoints"
    p.write_text("QGC WPL 100\n")
    with pytest.raises(ShowgenError, match="QGC WPL 110"):
        read_waypoints(p)
    p.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\n")
    with pytest.raises(ShowgenError, match=r"x.waypoints:2: 6 columns"):
        read_waypoints(p)


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_mission_set_reads_back_exactly(tmp_path, dialect):
    show = _show(dialect, per_net=2)
    missions = _missions(5, 2, dialect)
    write_mission_set(tmp_path, show, missions)
    man = read_manifest(tmp_path)
    verify_files(tmp_path, man)
    assert man.dialect == dialect and man.show == show.name
    assert [(n.network, n.first_sysid, n.last_sysid) for n in man.networks] == [
        (0, 1, 2),
        (1, 1, 2),
        (2, 1, 1),
    ]
    assert [(d.id, d.network, d.sysid) for d in man.drones] == [
        (1, 0, 1),
        (2, 0, 2),
        (3, 1, 1),
        (4, 1, 2),
        (5, 2, 1),
    ]
    for m, e in zip(missions, man.drones, strict=True):
        assert e.items == len(m.items)
        wp = read_waypoints(tmp_path / e.files["waypoints"])
        plan = read_plan(tmp_path / e.files["plan"])
        assert all(_same(a, b) for a, b in zip(m.items, wp, strict=True)) and len(wp) == len(
            m.items
        )
        assert all(_same(a, b) for a, b in zip(m.items, plan.items, strict=True))
        assert len(plan.items) == len(m.items) and plan.dialect == dialect
        if dialect == "ardupilot":
            assert (round(e.launch.lat_deg * 1e7), round(e.launch.lon_deg * 1e7)) == (
                m.items[0].x,
                m.items[0].y,
            )
    fence = read_fence(tmp_path, man)
    assert len(fence) == 4 and all(f.command == 5001 and f.param1 == 4.0 for f in fence)


def test_pymavlink_loads_every_waypoints_file_unchanged(tmp_path):
    """MAVProxy's ``wp load`` (pymavlink mavwp) reads each file, identity line included (a
    ``#`` comment to it), with every item unchanged."""
    from pymavlink import mavutil

    # mavwp builds MISSION_ITEM with mission_type when MAVLINK20 is set (showgen.link and sitl
    # set it on import): the dialect module must then be the MAVLink 2 one
    mavutil.set_dialect("ardupilotmega")
    show = _show()
    missions = _missions(3, 250)
    write_mission_set(tmp_path, show, missions)
    for m in missions:
        loader = mavwp.MAVWPLoader()
        n = loader.load(str(tmp_path / f"drone_{m.drone_id:04d}.waypoints"))
        assert n == len(m.items)
        for it in m.items:
            w = loader.wp(it.seq)
            got = MissionItem(
                seq=w.seq,
                frame=w.frame,
                command=w.command,
                current=w.current,
                autocontinue=w.autocontinue,
                param1=float(np.float32(w.param1)),
                param2=float(np.float32(w.param2)),
                param3=float(np.float32(w.param3)),
                param4=float(np.float32(w.param4)),
                x=int(round(w.x * 1e7)),
                y=int(round(w.y * 1e7)),
                z=float(np.float32(w.z)),
            )
            assert _same(it, got), (it, got)


def test_manifest_version_and_tampering_are_named(tmp_path):
    show = _show()
    write_mission_set(tmp_path, show, _missions(3, 250))
    man = read_manifest(tmp_path)
    p = tmp_path / "drone_0002.plan"
    p.write_text(p.read_text().replace('"cruiseSpeed"', '"cruiseSpeed" ', 1))
    with pytest.raises(ShowgenError, match=r"drone_0002\.plan.*drone 2"):
        verify_files(tmp_path, man)
    (tmp_path / "drone_0003.waypoints").unlink()
    data = json.loads((tmp_path / "manifest.json").read_text())
    data["version"] = 7
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(ShowgenError, match="version is 7"):
        read_manifest(tmp_path)
    data["version"] = 1
    data["drones"][1]["sysid"] = 9
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(ShowgenError, match=r"drone 2 .*sysid 9"):
        read_manifest(tmp_path)
    data["drones"][1]["sysid"] = 2
    data["drones"][0]["files"]["plan"] = "../etc/passwd"
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(ShowgenError, match="not a plain file name"):
        read_manifest(tmp_path)
    with pytest.raises(ShowgenError, match="no manifest"):
        read_manifest(tmp_path / "nowhere")


def test_failed_write_leaves_previous_set_whole(tmp_path, monkeypatch):
    show = _show()
    final = tmp_path / "set"
    with staged_folder(final) as stage:
        write_mission_set(stage, show, _missions(4, 250))
    before = {p.name: p.read_bytes() for p in final.iterdir()}
    verify_files(final, read_manifest(final))

    real = export_mod.atomic_write_text
    calls = {"n": 0}

    def failing(path, text):
        calls["n"] += 1
        if calls["n"] == 4:
            raise OSError("disk full (injected)")
        real(path, text)

    monkeypatch.setattr(export_mod, "atomic_write_text", failing)
    with pytest.raises(OSError, match="injected"), staged_folder(final) as stage:
        write_mission_set(stage, show, _missions(6, 250))
    after = {p.name: p.read_bytes() for p in final.iterdir()}
    assert after == before
    verify_files(final, read_manifest(final))
    assert [p.name for p in tmp_path.iterdir()] == ["set"]  # no staging folder left behind


# ---------------------------------------------------------------- built missions, from files


@pytest.fixture(scope="module")
def built_sets(tmp_path_factory):
    """conftest's small default-like show (a real choreography), built and written in both
    dialects."""
    from conftest import make_choreography, make_show

    from showgen.mission import build_missions

    choreo = make_choreography(make_show())
    out = {}
    for dialect in ("ardupilot", "px4"):
        show = make_show(dialect)
        missions = build_missions(show, choreo)
        folder = tmp_path_factory.mktemp(dialect)
        write_mission_set(folder, show, missions)
        out[dialect] = (show, missions, folder)
    return choreo, out


def test_built_files_load_unchanged_with_pymavlink(built_sets):
    _, sets = built_sets
    for _show, missions, folder in sets.values():
        man = read_manifest(folder)
        verify_files(folder, man)
        for m, e in zip(missions, man.drones, strict=True):
            loader = mavwp.MAVWPLoader()
            assert loader.load(str(folder / e.files["waypoints"])) == len(m.items) == e.items
            for it in m.items:
                w = loader.wp(it.seq)
                got = MissionItem(
                    seq=w.seq,
                    frame=w.frame,
                    command=w.command,
                    current=w.current,
                    autocontinue=w.autocontinue,
                    param1=float(np.float32(w.param1)),
                    param2=float(np.float32(w.param2)),
                    param3=float(np.float32(w.param3)),
                    param4=float(np.float32(w.param4)),
                    x=int(round(w.x * 1e7)),
                    y=int(round(w.y * 1e7)),
                    z=float(np.float32(w.z)),
                )
                assert _same(it, got), (it, got)
            assert all(
                _same(a, b)
                for a, b in zip(m.items, read_plan(folder / e.files["plan"]).items, strict=True)
            )


def test_timed_path_rebuilt_from_the_files_alone(built_sets):
    """Each drone's ArduPilot mission file, flown by the ArduCopter model from its launch
    slot (the manifest's), matches the choreography within 5 cm at every keyframe, and
    every absolute NAV_DELAY ends within a tick (2.5 ms, + 1 ms of millis) after its
    planned UTC second. PX4 timing is not modelled: its files are checked item for item
    above."""
    from showgen import flight, moves
    from showgen.autopilot import auto

    choreo, sets = built_sets
    traj = choreo.trajectories
    show, missions, folder = sets["ardupilot"]
    man = read_manifest(folder)
    read = []
    for m, e in zip(missions, man.drones, strict=True):
        items = read_waypoints(folder / e.files["waypoints"])
        read.append(dataclasses.replace(m, items=tuple(items)))
    homes = choreo.launch_positions
    pos = flight.fly_items(
        show.site,
        show.timing.start_utc,
        [m.items for m in read],
        homes,
        traj.t,
        moves.copter_params(show),
    )
    assert np.linalg.norm(pos - traj.positions, axis=2).max() < 0.05
    starts = [mv.t_start_s for mv in choreo.moves]
    flights = auto.fly_missions(
        flight.commands_of([m.items for m in read]),
        homes,
        moves.corners(show)[0],
        flight.MISSION_START_S,
        flight.epoch_ms(show.timing.start_utc),
    )
    for f in flights:
        ends = np.array([r.t_end_s for r in f.delays if r.absolute])
        assert len(ends) == len(starts)
        # verify_nav_delay: the first 2.5 ms tick after the second (the start's ms floored)
        assert np.all(ends > np.array(starts)) and np.all(ends <= np.array(starts) + 0.0035)


def test_manifest_fields_match_the_missions(built_sets):
    _, sets = built_sets
    show, missions, folder = sets["ardupilot"]
    data = json.loads((folder / "manifest.json").read_text())
    assert data["version"] == 1 and data["show"] == show.name
    assert data["start_utc"] == "2026-12-31T20:00:00Z" and data["dialect"] == "ardupilot"
    assert data["origin"] == {"lat_deg": 30.7503, "lon_deg": 103.9306, "alt_amsl_m": 500.0}
    assert data["networks"] == [{"network": 0, "sysids": [1, 4]}]
    d1 = data["drones"][0]
    assert set(d1) == {"id", "network", "sysid", "launch", "files", "items", "sha256"}
    assert d1["files"] == {"waypoints": "drone_0001.waypoints", "plan": "drone_0001.plan"}
    assert d1["items"] == len(missions[0].items)
    assert data["fence"]["file"] == "fence.plan" and data["fence"]["items"] == 4
    plan = json.loads((folder / "drone_0001.plan").read_text())
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    assert plan["mission"]["version"] == 2 and plan["mission"]["firmwareType"] == 3
    assert plan["geoFence"]["version"] == 2 and plan["rallyPoints"]["version"] == 2
    # ArduPilot's home is the plan's plannedHomePosition, not one of its items
    assert len(plan["mission"]["items"]) == len(missions[0].items) - 1
    assert plan["mission"]["plannedHomePosition"][:2] == [
        missions[0].items[0].x / 1e7,
        missions[0].items[0].y / 1e7,
    ]


def test_each_mission_file_names_its_drone(tmp_path):
    """The .waypoints' line after the header and the .plan's top-level "showgen" key name the
    drone and its address; each has a version that is checked on read."""
    from showgen.files.wpl import (
        MissionIdentity,
        identity_line,
        parse_mission_file,
        read_identity,
        read_mission_file,
    )

    show = _show(per_net=2)
    missions = _missions(3, 2)
    write_mission_set(tmp_path, show, missions)
    man = read_manifest(tmp_path)
    for m, e in zip(missions, man.drones, strict=True):
        want = MissionIdentity(m.drone_id, m.network, m.sysid)
        path = tmp_path / e.files["waypoints"]
        lines = path.read_text().splitlines()
        assert lines[0] == "QGC WPL 110"
        assert lines[1] == (
            f"# showgen mission version 1: drone {m.drone_id} network {m.network} sysid {m.sysid}"
        )
        ident, items = read_mission_file(path)
        assert ident == want and read_identity(path) == want
        assert len(items) == len(m.items)
        plan = read_plan(tmp_path / e.files["plan"])
        assert plan.identity == want
        raw = json.loads((tmp_path / e.files["plan"]).read_text())
        assert raw["showgen"] == {
            "drone": m.drone_id,
            "network": m.network,
            "sysid": m.sysid,
            "version": 1,
        }
    # a file without the line reads (foreign files, older sets): no identity
    assert parse_mission_file("QGC WPL 110\n")[0] is None
    text = (tmp_path / "drone_0001.waypoints").read_text()
    for bad, word in (
        (text.replace("version 1:", "version 2:"), "version 2, this showgen reads version 1"),
        (text.replace("drone 1 network", "drone one network"), "malformed identity"),
        (text + identity_line(MissionIdentity(1, 0, 1)) + "\n", "once, right after"),
    ):
        with pytest.raises(ShowgenError, match=word):
            parse_mission_file(bad, "x.waypoints")
    plan_path = tmp_path / "drone_0001.plan"
    raw = json.loads(plan_path.read_text())
    raw["showgen"]["version"] = 2
    plan_path.write_text(json.dumps(raw))
    with pytest.raises(ShowgenError, match=r"showgen.version is 2, this showgen reads version 1"):
        read_plan(plan_path)


def test_bulk_writers_name_the_drones_as_the_single_ones_do():
    from showgen.files.manifest import GeoPoint
    from showgen.files.qgcplan import format_plan, format_plans, plan_to_dict
    from showgen.files.wpl import ItemTexts, MissionIdentity

    ms = [_items(k) for k in (1, 2)]
    ids = [MissionIdentity(1, 0, 1), MissionIdentity(2, 1, 2)]
    home = [GeoPoint(30.0, 100.0, 5.0)] * 2
    kw = {"dialect": "ardupilot", "cruise_speed_ms": 5.0, "hover_speed_ms": 5.0}
    assert format_plans(ms, home, identities=ids, **kw) == [
        format_plan(plan_to_dict(m, home=home[0], identity=i, **kw))
        for m, i in zip(ms, ids, strict=True)
    ]
    assert ItemTexts.of(ms).waypoints(ids) == [
        format_waypoints(m, i) for m, i in zip(ms, ids, strict=True)
    ]
