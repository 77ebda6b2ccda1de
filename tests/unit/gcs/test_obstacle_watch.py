"""The watch for unmapped obstacles: seen within the detection range, once, blocking only across the plan."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from gcs.flight.obstacle_watch import ObstacleWatch
from gcs.flight.plan import NOMINAL_START_T_US
from gcs.flight.program import FlightProgram
from protocols.mission import Mission

S1 = Path(__file__).resolve().parents[3] / "missions" / "paper-s1-diamond.yaml"


def _mission(unmapped: list[dict], detection_range_m: float = 4.0) -> Mission:
    document = yaml.safe_load(S1.read_text())
    document["unmapped_obstacles"] = unmapped
    document["planner"] = {"detection_range_m": detection_range_m}
    return Mission.model_validate(document)


def _watch(mission: Mission) -> ObstacleWatch:
    return ObstacleWatch(FlightProgram.build(mission, None, NOMINAL_START_T_US))


def test_an_obstacle_across_the_path_is_seen_at_the_detection_range_once_and_blocks() -> None:
    mission = _mission([{"kind": "circle", "center_m": [0.0, 9.0], "radius_m": 0.5}])
    watch = _watch(mission)
    offsets = {k: tuple(v) for k, v in mission.formation_offsets().items()}
    assert watch.look(np.array([0.0, 4.0, 10.0]), 20_000_000, offsets) is None  # 4.5 m away
    sighting = watch.look(np.array([0.0, 4.6, 10.0]), 20_020_000, offsets)
    assert sighting is not None and sighting.index == 0 and sighting.blocks
    assert abs(sighting.distance_m - 3.9) < 1e-9
    assert sighting.planned_clearance_m < 0.0  # the leader's own path goes through it
    assert "goes through it" in sighting.describe(watch.margin_m)
    assert watch.look(np.array([0.0, 5.0, 10.0]), 20_040_000, offsets) is None  # not reported again


def test_an_obstacle_beside_the_planned_flight_is_seen_but_does_not_block() -> None:
    mission = _mission([{"kind": "circle", "center_m": [5.0, 3.0], "radius_m": 0.5}])
    watch = _watch(mission)
    offsets = {k: tuple(v) for k, v in mission.formation_offsets().items()}
    sighting = watch.look(np.array([2.0, 0.0, 10.0]), 20_000_000, offsets)  # F3's slot, 3.7 m away
    assert sighting is not None and not sighting.blocks
    assert abs(sighting.planned_clearance_m - 2.5) < 0.05  # F3 passes x = 2 at 3 m from the centre


def test_a_mission_without_unmapped_obstacles_sees_nothing() -> None:
    mission = _mission([])
    watch = _watch(mission)
    assert watch.look(np.zeros(3), 5_000_000, {1: (0.0, 0.0, 0.0)}) is None
