"""MAVLink 2 signing: with a key set the fake vehicle signs what it sends and ignores
unsigned, badly signed and replayed messages."""

from __future__ import annotations

import pytest
from sitl_support import Ground, free_udp_port, mavlink

from sitl import Fleet, Item, VehicleSpec, signing_key_from_hex

HOME = (30.7503, 103.9306, 500.0)
KEY = bytes(range(32))
OTHER = bytes(range(1, 33))


def items(n: int) -> list[Item]:
    return [
        Item(
            i,
            0 if i == 0 else 6,
            16,
            0,
            1,
            0.0,
            0.0,
            0.0,
            float("nan"),
            307503000 + i,
            1039306000 + i,
            500.0 if i == 0 else 20.0,
        )  # fmt: skip
        for i in range(n)
    ]


@pytest.fixture(scope="module")
def signed_fleet():
    port = free_udp_port()
    fleet = Fleet([VehicleSpec(1, HOME)], base_port=port, signing_key=KEY, telemetry_hz=1.0)
    fleet.start()
    yield fleet, port
    fleet.stop()


def test_signed_ground_station_uploads_and_sees_signed_messages(signed_fleet):
    fleet, port = signed_fleet
    v = fleet.vehicle(1)
    with Ground(port, peer=v.address, signing_key=KEY, timeout_s=0.5) as ground:
        result, _ = ground.upload(items(5), request_wait_s=0.5)
        assert result == mavlink.MAV_MISSION_ACCEPTED
        assert len(v.mission()) == 5
        hb = ground.wait("HEARTBEAT", 2.5)
        assert hb is not None and hb.get_signed()


def test_unsigned_and_wrongly_signed_writes_are_ignored(signed_fleet):
    fleet, port = signed_fleet
    v = fleet.vehicle(1)
    before = v.mission()
    rejected = v.rejected_unsigned
    for key, sign in (
        (None, True),  # no key at all
        (OTHER, True),  # the wrong key
        (KEY, False),  # the right key, but unsigned
    ):
        with Ground(port, peer=v.address, signing_key=key, sign=sign, timeout_s=0.5) as ground:
            result, _ = ground.upload(items(2), retries=1)
            assert result is None  # not even a MISSION_REQUEST_INT
            ack = ground.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=0.5)
            assert ack is None
            if key is None:  # a station without a key still reads its (signed) heartbeats
                assert ground.wait("HEARTBEAT", 2.5) is not None
    assert v.mission() == before
    assert not v.state().armed
    assert v.call(lambda: v.rejected_unsigned) > rejected


def test_a_replayed_signed_message_is_ignored(signed_fleet):
    fleet, port = signed_fleet
    v = fleet.vehicle(1)
    with Ground(port, peer=v.address, signing_key=KEY) as ground:
        msg = ground.mav.command_long_encode(
            1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            0, 0, 0, 0, 0, 0,
        )  # fmt: skip
        packet = msg.pack(ground.mav)
        ground.sock.sendto(packet, v.address)
        assert ground.wait("COMMAND_ACK", 1.0) is not None
        ground.sock.sendto(packet, v.address)  # the same bytes, same timestamp
        assert ground.wait("COMMAND_ACK", 1.0) is None


def test_signing_key_file_format():
    assert signing_key_from_hex(KEY.hex() + "\n") == KEY
    with pytest.raises(ValueError, match="64 hex digits"):
        signing_key_from_hex("abcd")
    with pytest.raises(ValueError, match="64 hex digits"):
        signing_key_from_hex("zz" * 32)
