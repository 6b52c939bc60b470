"""The many-missions-at-once writers give the very text of the one-mission writers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import make_choreography, make_show

from showgen.files.export import fence_polygons, launch_point, launch_points
from showgen.files.qgcplan import format_plan, format_plans, plan_to_dict
from showgen.files.wpl import format_waypoints, format_waypoints_many
from showgen.mission import build_missions


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_plans_and_waypoints_texts_are_the_reference_texts(dialect):
    show = make_show(dialect, n_side=3)
    lights = dataclasses.replace(
        show.mission.lights, mode="servo" if dialect == "px4" else "script"
    )
    show = dataclasses.replace(show, mission=dataclasses.replace(show.mission, lights=lights))
    missions = list(build_missions(show, make_choreography(show)))
    # odd values a file must carry exactly: negative zero, a NaN, tiny and huge floats
    items = list(missions[0].items)
    items[3] = dataclasses.replace(items[3], param3=-0.0, param4=float("nan"), z=1e-40)
    items[4] = dataclasses.replace(items[4], param2=3.4e38, x=-1, y=-12_345_678)
    missions[0] = dataclasses.replace(missions[0], items=tuple(items))
    homes = launch_points(show, tuple(missions))
    assert homes == [launch_point(show, m) for m in missions]
    polygons = fence_polygons(show)
    kw = dict(
        dialect=dialect,
        cruise_speed_ms=show.limits.max_speed_h_ms,
        hover_speed_ms=show.limits.max_speed_h_ms,
        fence_polygons=polygons,
    )
    plans = format_plans([m.items for m in missions], homes, **kw)
    for m, home, text in zip(missions, homes, plans, strict=True):
        assert text == format_plan(plan_to_dict(m.items, home=home, **kw))
    # a mission with nothing but its home: "items": [] as json writes it
    only_home = missions[0].items[:1] if dialect == "ardupilot" else ()
    assert format_plans([only_home], homes[:1], **kw)[0] == format_plan(
        plan_to_dict(only_home, home=homes[0], **kw)
    )
    cols = list(
        zip(
            *[
                (
                    it.seq,
                    it.current,
                    it.frame,
                    it.command,
                    it.param1,
                    it.param2,
                    it.param3,
                    it.param4,
                    it.x,
                    it.y,
                    it.z,
                    it.autocontinue,
                )
                for m in missions
                for it in m.items
            ],
            strict=True,
        )
    )
    start = np.concatenate([[0], np.cumsum([len(m.items) for m in missions])]).tolist()
    texts = format_waypoints_many(*cols[:4], tuple(cols[4:8]), *cols[8:], start)
    assert texts == [format_waypoints(m.items) for m in missions]


def test_manifest_text_is_what_json_writes():
    import json

    from showgen.files.manifest import (
        DroneEntry,
        FenceEntry,
        GeoPoint,
        Manifest,
        format_manifest,
        manifest_to_dict,
        networks_of,
    )

    show = make_show()
    drones = tuple(
        DroneEntry(
            id=i,
            network=(i - 1) // 250,
            sysid=(i - 1) % 250 + 1,
            launch=GeoPoint(30.75 + i * 1e-7, 103.93 - i * 1e-7, 500.0 if i % 2 else 500),
            files={"waypoints": f"drone_{i:04d}.waypoints", "plan": f"drone_{i:04d}.plan"},
            items=20 + i,
            sha256={f"drone_{i:04d}.waypoints": "a" * 64, f"drone_{i:04d}.plan": "b" * 64},
        )
        for i in range(1, 260)
    )
    for ds, fence in ((drones, FenceEntry("fence.plan", 4, "c" * 64)), ((), None)):
        m = Manifest(
            version=1,
            show=show.name,
            start_utc=show.timing.start_utc,
            dialect="ardupilot",
            drones_per_network=250,
            origin=GeoPoint(30.75, 103.93, 500.0),
            networks=networks_of(len(ds), 250),
            drones=ds,
            fence=fence,
        )
        assert format_manifest(m) == json.dumps(manifest_to_dict(m), indent=2) + "\n"
