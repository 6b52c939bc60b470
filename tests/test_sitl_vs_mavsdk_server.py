"""One pymavlink ground station, two vehicle sides: MAVSDK's own (ComponentType.AUTOPILOT,
MissionRawServer) and sitl's. Where the protocol prescribes, they must answer alike; where
ArduPilot departs from the spec, sitl must do what ArduPilot does and MAVSDK what the spec says.
"""

from __future__ import annotations

import time

import pytest
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer
from sitl_support import Ground, free_udp_port, mavlink

from sitl import Fleet, Item, VehicleSpec
from sitl.mission_server import stored_form

HOME = (30.7503, 103.9306, 500.0)
ANSWERS = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT")
ITEMS = [
    Item(i, 0 if i == 0 else 6, 16 if i != 1 else 22, 0, 1, float(i % 2), 0.25, 0.0,
         float("nan"), 307503000 + 11 * i, 1039306000 - 13 * i, 500.0 if i == 0 else 20.5 + i)
    for i in range(5)
]  # fmt: skip


def _enc(g: Ground, it: Item):
    return g.mav.mission_item_int_encode(
        1, 1, it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1, it.param2,
        it.param3, it.param4, it.x, it.y, it.z, 0,
    )  # fmt: skip


def _answer(g: Ground) -> tuple | None:
    m = g.wait(ANSWERS, 1.5, lambda m: m.get_srcSystem() == 1)
    if m is None:
        return None
    kind = m.get_type()
    if kind == "MISSION_ACK":
        return (kind, m.type, m.target_system, m.target_component)
    if kind == "MISSION_COUNT":
        return (kind, m.count)
    return (kind, m.seq, m.target_system, m.target_component)


def _script(g: Ground, stored=None) -> dict[str, list]:
    """The same exchange against either vehicle side; every answer recorded."""
    out: dict[str, list] = {}
    g.send(g.mav.mission_count_encode(1, 1, len(ITEMS), 0))
    out["in order"] = [_answer(g)]
    for it in ITEMS:
        g.send(_enc(g, it))
        out["in order"].append(_answer(g))
    if stored is not None:
        out["stored"] = stored()
    g.send(_enc(g, ITEMS[-1]))  # the last item again, after the upload is over
    out["late duplicate"] = [_answer(g)]
    g.send(g.mav.mission_count_encode(1, 1, 3, 0))
    out["out of order"] = [_answer(g)]
    g.send(_enc(g, ITEMS[2]))  # not the one requested
    out["out of order"].append(_answer(g))
    for it in ITEMS[:3]:
        g.send(_enc(g, it))
        out["out of order"].append(_answer(g))
    g.send(g.mav.mission_count_encode(1, 1, 0, 0))
    out["empty"] = [_answer(g)]
    g.send(g.mav.mission_request_list_encode(1, 1, 0))
    out["empty"].append(_answer(g))
    return out


@pytest.fixture(scope="module")
def both() -> dict[str, tuple[dict[str, list], list]]:
    results = {}
    # MAVSDK's vehicle side, sending to our ground station
    port = free_udp_port()
    with Ground(port) as g:
        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = 1
        mavsdk = Mavsdk(cfg)
        try:
            mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
            server = MissionRawServer(mavsdk.server_component())
            received: list = []
            server.subscribe_incoming_mission(
                lambda _r, plan, _u: received.append(list(plan.mission_items))
            )
            assert g.wait("HEARTBEAT", 3.0) is not None
            script = _script(g)
            time.sleep(0.3)
            results["mavsdk"] = (script, received)
        finally:
            mavsdk.destroy()
    # sitl's vehicle side
    port = free_udp_port()
    with Fleet([VehicleSpec(1, HOME)], base_port=port) as fleet, Ground(port) as g:
        v = fleet.vehicle(1)
        g.peers[0] = v.address
        script = _script(g, stored=lambda: list(v.mission()))
        results["sitl"] = (script, [script["stored"]])
    return results


def test_in_order_upload_is_answered_alike(both):
    """Requests 0..n-1 addressed to the uploader, then ACCEPTED: MAVSDK asks with
    MISSION_REQUEST_INT, ArduPilot 4.5 (sitl) with MISSION_REQUEST."""
    for who, kind in (("mavsdk", "MISSION_REQUEST_INT"), ("sitl", "MISSION_REQUEST")):
        want = [(kind, i, 255, 190) for i in range(len(ITEMS))]
        want.append(("MISSION_ACK", mavlink.MAV_MISSION_ACCEPTED, 255, 190))
        assert both[who][0]["in order"] == want


def test_both_store_the_mission_field_for_field(both):
    mavsdk_first = both["mavsdk"][1][0]
    assert len(mavsdk_first) == len(ITEMS)
    for sent, got in zip(ITEMS, mavsdk_first, strict=True):
        assert sent.same_fields(Item(**{k: getattr(got, k) for k in Item.__dataclass_fields__}))
    sitl_first = both["sitl"][1][0]
    assert len(sitl_first) == len(ITEMS)
    # the fake ArduCopter keeps its canonical form (seq 0: its own home)
    want = [stored_form(a) for a in ITEMS[1:]]
    assert all(a.same_fields(b) for a, b in zip(want, sitl_first[1:], strict=True))


def test_empty_upload_and_list_are_answered_alike(both):
    want = [("MISSION_ACK", mavlink.MAV_MISSION_ACCEPTED, 255, 190), ("MISSION_COUNT", 0)]
    assert both["mavsdk"][0]["empty"] == want
    assert both["sitl"][0]["empty"] == want


def test_out_of_order_item_spec_versus_ardupilot(both):
    """The spec: drop it and re-request the expected item (MAVSDK). ArduPilot: answer
    MAV_MISSION_INVALID_SEQUENCE and keep waiting for the expected item (sitl). Both then
    take the right items and accept."""
    m = both["mavsdk"][0]["out of order"]
    s = both["sitl"][0]["out of order"]
    # ArduPilot 4.5 requests with MISSION_REQUEST (queued_request_send), MAVSDK with _INT
    assert m[0] == ("MISSION_REQUEST_INT", 0, 255, 190)
    assert s[0] == ("MISSION_REQUEST", 0, 255, 190)
    assert m[1] == ("MISSION_REQUEST_INT", 0, 255, 190)
    assert s[1] == ("MISSION_ACK", mavlink.MAV_MISSION_INVALID_SEQUENCE, 255, 190)
    tail = [("MISSION_REQUEST_INT", 1, 255, 190), ("MISSION_REQUEST_INT", 2, 255, 190),
            ("MISSION_ACK", mavlink.MAV_MISSION_ACCEPTED, 255, 190)]  # fmt: skip
    assert m[2:] == tail
    assert s[2:] == [(k.replace("_INT", "") if k.startswith("MISSION_REQ") else k, *r)
                     for k, *r in tail]  # fmt: skip
    assert len(both["mavsdk"][1]) >= 2 and len(both["mavsdk"][1][1]) == 3


def test_late_duplicate_spec_versus_ardupilot(both):
    """An item after the final ACK: MAVSDK ignores it; ArduPilot (sitl) answers
    MAV_MISSION_ERROR, which is why a lost final ACK must be settled by read-back."""
    assert both["mavsdk"][0]["late duplicate"] == [None]
    assert both["sitl"][0]["late duplicate"] == [
        ("MISSION_ACK", mavlink.MAV_MISSION_ERROR, 255, 190)
    ]
