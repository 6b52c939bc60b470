"""The build refuses missions that would reach an absolute NAV_DELAY late under the model."""

from __future__ import annotations

import dataclasses

import pytest

from showgen import choreograph, mission
from showgen.errors import ShowgenError
from showgen.mission.fleetfly import ItemColumns, fly_missions
from showgen.mission.items import (
    MAV_CMD_DO_CHANGE_SPEED,
    MIN_DELAY_SPARE_S,
    SPEED_TYPE_GROUNDSPEED,
    _check_delay_spare,
)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    choreo_helpers = pytest.importorskip("choreo_helpers")
    show = choreo_helpers.small_show(tmp_path_factory.mktemp("spare"), n=4, rows=2, cols=2)
    choreo = choreograph.choreograph(show, choreo_helpers.small_displays(4))
    return show, mission.build_missions(show, choreo)


def test_built_missions_reach_every_absolute_delay_with_time_to_spare(small):
    show, missions = small
    flight = fly_missions(show, ItemColumns.from_items([m.items for m in missions]))
    assert len(flight.delay_spare_s) >= 4 * 3  # every drone, every display
    assert flight.delay_spare_s.min() >= MIN_DELAY_SPARE_S - 1e-6


def test_a_drone_slowed_after_building_is_refused_naming_it(small):
    show, missions = small
    items = [list(m.items) for m in missions]
    # drone 3 crawls at 0.2 m/s from its first horizontal speed change after liftoff
    for k, it in enumerate(items[2]):
        if (
            k > 5
            and it.command == MAV_CMD_DO_CHANGE_SPEED
            and it.param1
            in (
                0,
                SPEED_TYPE_GROUNDSPEED,
            )
        ):
            items[2][k] = dataclasses.replace(it, param2=0.2)
    with pytest.raises(ShowgenError, match=r"drone 3: .*NAV_DELAY \(item seq \d+\).*short"):
        _check_delay_spare(show, [tuple(x) for x in items])
    _check_delay_spare(show, [m.items for m in missions])  # the built ones pass
