"""showgen.link without vehicles: fleet.yaml, signing keys, read-back comparison, the checks
made before anything is sent, and `showgen upload --dry-run`."""

from __future__ import annotations

import dataclasses
import json
import socket
from pathlib import Path

import numpy as np
import pytest
from upload_kit import free_udp_ports, make_items, write_fleet, write_mission_set

from showgen.cli import main
from showgen.errors import ConfigError, ShowgenError
from showgen.link import (
    Connection,
    compare_items,
    parse_connection,
    prepare_upload,
    read_fleet_file,
    read_signing_key,
)
from showgen.link.prepare import parse_only
from showgen.link.wire import Codec, item_to_message, mavlink, message_to_item

# ---- fleet.yaml ------------------------------------------------------------------------------


def test_fleet_reads_networks(tmp_path: Path) -> None:
    path = write_fleet(
        tmp_path / "fleet.yaml",
        [(0, "udpin:127.0.0.1:14550", [1, 2, 3]), (1, "udpout:[::1]:14560", [1, 2])],
    )
    fleet = read_fleet_file(path)
    assert [n.network for n in fleet.networks] == [0, 1]
    assert fleet.network(0).connection == Connection("udpin", "127.0.0.1", 14550)
    assert fleet.network(1).connection == Connection("udpout", "::1", 14560)
    assert fleet.network(1).sysids == (1, 2)
    assert fleet.network(2) is None


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("networks: []\n", "version"),
        ("version: 2\nnetworks: []\n", "version 1"),
        ("version: 1\nnetwork: []\n", "unknown key"),
        (
            "version: 1\nnetworks:\n  - network: 0\n    connection: tcp:1.2.3.4:5\n    sysids: [1]\n",
            "line 3",
        ),
        (
            "version: 1\nnetworks:\n  - network: 0\n    connection: udpin:127.0.0.1:99999\n    sysids: [1]\n",
            "port",
        ),
        (
            "version: 1\nnetworks:\n  - network: 0\n    connection: udpin:127.0.0.1:1\n    sysids: [0]\n",
            "1..250",
        ),
        (
            "version: 1\nnetworks:\n  - network: 0\n    connection: udpin:127.0.0.1:1\n    sysids: [1, 1]\n",
            "twice",
        ),
        ("version: 1\nnetworks:\n  - network: 0\n    connection: udpin:127.0.0.1:1\n", "sysids"),
        (
            "version: 1\nnetworks:\n  - network: 0\n    connection: udpin:127.0.0.1:1\n    sysid: [1]\n",
            "line 3",
        ),
        ("version: 1\nnetworks: [\n", "YAML"),
    ],
)
def test_fleet_errors_name_the_cause(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "fleet.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=needle) as err:
        read_fleet_file(path)
    assert str(path) in str(err.value)


def test_fleet_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        read_fleet_file(tmp_path / "nope.yaml")


def test_parse_connection_rejects_serial() -> None:
    with pytest.raises(ConfigError, match="udpin"):
        parse_connection("/dev/ttyACM0")


# ---- signing keys ----------------------------------------------------------------------------


def test_signing_key_file(tmp_path: Path) -> None:
    p = tmp_path / "key"
    p.write_text("00ff" * 16 + "\n")
    assert read_signing_key(p) == bytes.fromhex("00ff" * 16)
    p.write_text("00ff" * 15)
    with pytest.raises(ShowgenError, match="64 hex digits"):
        read_signing_key(p)
    p.write_text("zz" * 32)
    with pytest.raises(ShowgenError, match="hexadecimal"):
        read_signing_key(p)
    with pytest.raises(ShowgenError, match="not found"):
        read_signing_key(tmp_path / "absent")


def test_signed_messages_verify_only_with_the_key() -> None:
    key = bytes(range(32))
    sender = Codec(key)
    data = sender.encode(mavlink.MAVLink_mission_count_message(1, 1, 5, 0))
    assert data[2] & mavlink.MAVLINK_IFLAG_SIGNED
    receiver = mavlink.MAVLink(None)
    receiver.signing.secret_key = key
    (msg,) = receiver.parse_buffer(data)
    assert msg.count == 5 and receiver.signing.goodsig_count == 1
    wrong = mavlink.MAVLink(None)
    wrong.signing.secret_key = bytes(32)
    wrong.robust_parsing = True
    msgs = wrong.parse_buffer(data)
    assert all(m.get_type() == "BAD_DATA" for m in msgs or [])
    assert wrong.signing.badsig_count == 1


# ---- items on the wire and the read-back comparison ------------------------------------------


def test_items_cross_the_wire_exactly() -> None:
    items = make_items(7, 40)
    tx, rx = Codec(), Codec(src_system=1, src_component=1)
    for it in items:
        (msg,) = rx.decode(tx.encode(item_to_message(it, 1, 1)))
        assert compare_items((it,), (message_to_item(msg),), 0) is None


def test_compare_items_float32_and_nan() -> None:
    items = make_items(3, 12)
    again = tuple(dataclasses.replace(it) for it in items)
    assert compare_items(items, again, 0) is None  # NaN equals NaN
    # a value that only differs beyond float32 is the same on the wire
    z = items[5].z
    assert compare_items(items[5:6], (dataclasses.replace(items[5], z=z + 1e-12),), 0) is None
    nudged = float(np.nextafter(np.float32(z), np.float32(1e9)))
    diff = compare_items(items[5:6], (dataclasses.replace(items[5], z=nudged),), 0)
    assert diff is not None and "item 5 field z" in diff
    diff = compare_items(items, items[:-1], 0)
    assert diff is not None and "holds 11 items, the file 12" in diff
    changed = list(items)
    changed[4] = dataclasses.replace(items[4], x=items[4].x + 1)
    assert "item 4 field x" in compare_items(items, tuple(changed), 0)
    nan_lost = list(items)
    nan_lost[1] = dataclasses.replace(items[1], param4=0.0)
    assert "item 1 field param4" in compare_items(items, tuple(nan_lost), 0)
    # `current` is the vehicle's state, not mission content
    cur = list(items)
    cur[0] = dataclasses.replace(items[0], current=0)
    assert compare_items(items, tuple(cur), 0) is None


# ---- --only and the checks before sending ----------------------------------------------------


def test_parse_only() -> None:
    assert parse_only(None) is None
    assert parse_only("3,17") == [3, 17]
    assert parse_only("5-7, 2") == [2, 5, 6, 7]
    for bad in ("x", "0", "7-3", ","):
        with pytest.raises(ShowgenError, match="--only"):
            parse_only(bad)


@pytest.fixture
def mission_set(tmp_path: Path) -> Path:
    return write_mission_set(tmp_path / "missions", {d: make_items(d, 10) for d in range(1, 5)})


def test_prepare_upload_reads_everything(mission_set: Path, tmp_path: Path) -> None:
    fleet = write_fleet(tmp_path / "f.yaml", [(0, "udpin:127.0.0.1:14550", [1, 2, 3, 4])])
    plan = prepare_upload(mission_set, fleet, None, fence=True)
    assert [j.drone_id for j in plan.jobs] == [1, 2, 3, 4]
    assert plan.fence_items == 4 and plan.jobs[0].fence is not None
    assert compare_items(make_items(3, 10), plan.jobs[2].items, 0) is None
    only = prepare_upload(mission_set, fleet, "2,4")
    assert [j.drone_id for j in only.jobs] == [2, 4] and only.jobs[0].fence is None
    with pytest.raises(ShowgenError, match="drone 9"):
        prepare_upload(mission_set, fleet, "9")


def test_tampered_file_is_refused_naming_it(mission_set: Path, tmp_path: Path) -> None:
    fleet = write_fleet(tmp_path / "f.yaml", [(0, "udpin:127.0.0.1:14550", [1, 2, 3, 4])])
    p = mission_set / "drone_0003.waypoints"
    p.write_text(p.read_text().replace("\t21\t", "\t20\t", 1))
    with pytest.raises(ShowgenError, match="drone_0003.waypoints") as err:
        prepare_upload(mission_set, fleet)
    assert "SHA-256" in str(err.value)


def test_unreachable_drone_is_refused(mission_set: Path, tmp_path: Path) -> None:
    fleet = write_fleet(tmp_path / "f.yaml", [(0, "udpin:127.0.0.1:14550", [1, 2, 4])])
    with pytest.raises(ShowgenError, match=r"drone 3 \(network 0, sysid 3\)"):
        prepare_upload(mission_set, fleet)
    assert len(prepare_upload(mission_set, fleet, "1,2,4").jobs) == 3
    with pytest.raises(ShowgenError, match="--fleet"):
        prepare_upload(mission_set, None)
    with pytest.raises(ShowgenError, match="not a folder"):
        prepare_upload(tmp_path / "nothing", fleet)


def _quiet_listener(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    s.settimeout(0.3)
    return s


def test_cli_dry_run_sends_nothing(
    mission_set: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (port,) = free_udp_ports(1)
    listener = _quiet_listener(port)
    fleet = write_fleet(tmp_path / "f.yaml", [(0, f"udpout:127.0.0.1:{port}", [1, 2, 3, 4])])
    try:
        # a hand-made set without a parameter sheet: --params skip (the default, set, refuses it)
        code = main(
            [
                "upload",
                str(mission_set),
                "--fleet",
                str(fleet),
                "--dry-run",
                "--fence",
                "--params",
                "skip",
            ]
        )
        out = capsys.readouterr().out
        assert code == 0
        assert "nothing sent" in out and "4 drones" in out and "40 mission items" in out
        assert "4 fence items" in out
        with pytest.raises(TimeoutError):
            listener.recvfrom(2048)
    finally:
        listener.close()


def test_cli_tampered_exits_2_and_sends_nothing(
    mission_set: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (port,) = free_udp_ports(1)
    listener = _quiet_listener(port)
    fleet = write_fleet(tmp_path / "f.yaml", [(0, f"udpout:127.0.0.1:{port}", [1, 2, 3, 4])])
    (mission_set / "drone_0002.plan").write_text("{}")
    report = tmp_path / "r.json"
    try:
        code = main(["upload", str(mission_set), "--fleet", str(fleet), "--json", str(report)])
        err = capsys.readouterr().err
        assert code == 2
        assert "drone_0002.plan" in err and "Traceback" not in err
        assert not report.exists()
        with pytest.raises(TimeoutError):
            listener.recvfrom(2048)
    finally:
        listener.close()


def test_cli_bad_manifest_version(
    mission_set: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fleet = write_fleet(tmp_path / "f.yaml", [(0, "udpin:127.0.0.1:14550", [1, 2, 3, 4])])
    m = json.loads((mission_set / "manifest.json").read_text())
    m["version"] = 99
    (mission_set / "manifest.json").write_text(json.dumps(m))
    assert main(["upload", str(mission_set), "--fleet", str(fleet), "--dry-run"]) == 2
    assert "version" in capsys.readouterr().err


# ---- progress and table ----------------------------------------------------------------------


def _results() -> list:
    from showgen.link import DroneResult

    ok = DroneResult(1, 0, 1, 23, result="verified", time_s=0.41, retries=2)
    bad = DroneResult(
        2, 0, 2, 23, failure="rejected", reason="mission upload rejected with MAV_MISSION_NO_SPACE"
    )
    return [ok, bad]


def test_progress_plain_lines_and_bar() -> None:
    import io

    from showgen.link.progress import UploadProgress

    plain = io.StringIO()
    p = UploadProgress(2, plain, tty=False)
    for r in _results():
        p(r)
    lines = plain.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in plain.getvalue()
    assert "drone 1 (network 0, sysid 1): verified, 23 items" in lines[0] and "[1/2]" in lines[0]
    assert "drone 2 (network 0, sysid 2): FAILED: mission upload rejected" in lines[1]
    term = io.StringIO()
    p = UploadProgress(2, term, tty=True)
    for r in _results():
        p(r)
    text = term.getvalue()
    assert "\r" in text and "[###############---------------] 1/2" in text
    assert "2/2 drones, 1 failed" in text and text.endswith("\n")


def test_table_and_report() -> None:
    from showgen.link.progress import format_table, report_dict

    table = format_table(_results()).splitlines()
    assert table[0].split() == [
        "drone",
        "network",
        "sysid",
        "items",
        "result",
        "time_s",
        "retries",
        "reason",
    ]
    assert table[1].split()[:7] == ["1", "0", "1", "23", "verified", "0.41", "2"]
    assert table[2].split()[4] == "FAILED" and table[2].endswith("MAV_MISSION_NO_SPACE")
    doc = report_dict(
        _results(),
        show="s",
        missions="m",
        fleet="f",
        started_utc="t",
        wall_s=1.0,
        signed=False,
        fence=False,
    )
    assert doc["version"] == 1 and doc["verified"] == 1 and doc["failed"] == 1 and not doc["ok"]
    assert json.loads(json.dumps(doc))["drones"][1]["failure"] == "rejected"


def test_id_ranges_round_trip_through_only() -> None:
    from showgen.link.prepare import id_ranges as _id_ranges

    for ids in ([1, 2, 3, 7], [4], [1, 3, 5], [2, 3, 4, 5, 9, 10, 12]):
        text = _id_ranges(ids)
        assert parse_only(text) == sorted(ids)
    assert _id_ranges([5, 1, 2, 3]) == "1-3,5"


def test_keyed_ground_drops_badly_signed_packets() -> None:
    key = bytes(range(32))
    ground = Codec(key)
    item = make_items(1, 4)[0]

    def packet(codec: Codec) -> bytes:
        return codec.encode(item_to_message(item, 255, 190))

    assert ground.decode_packet(packet(Codec(key, src_system=1))) is not None
    # with a key every packet must be signed: an unsigned one is refused ...
    assert ground.decode_packet(packet(Codec(src_system=2))) is None
    # ... unless --allow-unsigned loosens it; a forged signature is refused either way
    loose = Codec(key, allow_unsigned=True)
    assert loose.decode_packet(packet(Codec(src_system=2))) is not None
    assert loose.decode_packet(packet(Codec(bytes(32), src_system=3))) is None
    assert ground.decode_packet(packet(Codec(bytes(32), src_system=3))) is None  # forged
    bad = bytearray(packet(Codec(src_system=4)))
    bad[12] ^= 0xFF  # payload corrupted: CRC fails
    assert ground.decode_packet(bytes(bad)) is None


def test_ardupilot_home_checked_against_the_launch_slot() -> None:
    items = make_items(5, 10)
    home = items[0]
    # ArduPilot reads back the home it set from GPS: 0.8 m north and 2 m up of the slot
    moved = dataclasses.replace(home, x=home.x + 72, z=home.z + 2.0)
    held = (moved, *items[1:])
    assert "item 0 field x" in compare_items(items, held, 0)  # exact by default
    notes: list[str] = []
    assert compare_items(items, held, 0, home_tolerance_m=1.5, notes=notes) is None
    assert notes and "0.80 m from the launch slot" in notes[0] and "+2.0 m up" in notes[0]
    far = (dataclasses.replace(home, x=home.x + 300), *items[1:])  # 3.3 m: the next slot over
    diff = compare_items(items, far, 0, home_tolerance_m=1.5)
    assert diff is not None and "3.33 m from its launch slot" in diff and "right slot" in diff
    wrong_cmd = (dataclasses.replace(moved, command=22), *items[1:])
    assert "item 0 (home): field command" in compare_items(
        items, wrong_cmd, 0, home_tolerance_m=1.5
    )
    # only item 0 of a mission gets the tolerance
    later = list(items)
    later[3] = dataclasses.replace(items[3], x=items[3].x + 1)
    assert "item 3 field x" in compare_items(items, tuple(later), 0, home_tolerance_m=1.5)


def test_home_tolerance_from_the_launch_spacing(mission_set: Path, tmp_path: Path) -> None:
    from showgen.files import read_manifest
    from showgen.link.prepare import home_tolerance_m

    # upload_kit's slots lie about 0.6 m apart: half of it, at least 0.5 m
    assert home_tolerance_m(read_manifest(mission_set)) == pytest.approx(0.5)
    fleet = write_fleet(tmp_path / "f.yaml", [(0, "udpin:127.0.0.1:14550", [1, 2, 3, 4])])
    assert prepare_upload(mission_set, fleet).jobs[0].home_tolerance_m == pytest.approx(0.5)


def test_fast_codec_frames_and_reads_as_pymavlink_does() -> None:
    """The unsigned fast path (wire.Codec.frame / decode_fast) writes the bytes pymavlink
    writes, reads what pymavlink reads, and refuses a bad CRC."""
    import math

    from pymavlink.generator.mavcrc import x25crc_slow

    from showgen.link.wire import (
        MISSION_ITEM_INT_CRC_EXTRA,
        MSG_ID_MISSION_ITEM_INT,
        Codec,
        item_payload,
        item_to_message,
        mavlink,
        x25_crc,
    )
    from showgen.model import MissionItem

    for data in (b"", b"\x00", bytes(range(256)), b"\xfd\x09" * 31):
        assert x25_crc(data) == x25crc_slow(data).crc
    it = MissionItem(5, 3, 16, 0, 1, 0.5, 0.0, -0.0, float("nan"), 307503000, -1039306000, 12.25)
    fast, ref = Codec(), Codec()
    msg = item_to_message(it, 7, 1)
    ref.mav.send(msg)
    assert (
        fast.frame(
            MSG_ID_MISSION_ITEM_INT, MISSION_ITEM_INT_CRC_EXTRA, item_payload(fast, it, 7, 1)
        )
        == ref._sink.data
    )
    for m in (
        msg,
        mavlink.MAVLink_mission_request_message(255, 190, 17, 0),
        mavlink.MAVLink_mission_request_int_message(255, 190, 0, 1),
        mavlink.MAVLink_mission_ack_message(255, 190, 0, 0),
        mavlink.MAVLink_mission_count_message(1, 1, 200, 0),
        mavlink.MAVLink_mission_request_list_message(1, 1, 0),
        mavlink.MAVLink_heartbeat_message(2, 3, 81, 4, 3, 3),
    ):
        packet = fast.encode(m)
        ref.mav.send(m)
        assert packet == ref._sink.data, m.get_type()
        got, want = Codec().decode_fast(packet), Codec().decode_packet(packet)
        assert got is not None and got.get_type() == want.get_type()
        assert (got.get_seq(), got.get_srcSystem(), got.get_srcComponent()) == (
            want.get_seq(),
            want.get_srcSystem(),
            want.get_srcComponent(),
        )
        for f in m.fieldnames:
            a, b = getattr(got, f), getattr(want, f)
            assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), f
    bad = bytearray(packet)
    bad[12] ^= 1
    assert Codec().decode_fast(bytes(bad)).get_type() == "BAD_DATA"
    # signed links keep pymavlink (signature and replay rules)
    assert Codec(signing_key=bytes(32)).decode_fast(packet) is None
