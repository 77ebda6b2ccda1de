"""Seeded random obstacle fields written as mission files, for the generality scenario tests.

A field is solvable by construction: every obstacle keeps clear of a straight corridor along the
leader's route (wide enough for a single file) and of every vehicle's slot at the start and at the
goal, so a line through the corridor always exists. Missions are built from
``missions/paper-s3-case2-gap.yaml`` (its gains, timing, safety and planner sections), with the
vehicles, formations, obstacles and reference replaced, and are validated with ``load_mission``.
Frames: ENU metres, the swarm flying south (heading -90 deg) from ``START_M`` to ``GOAL_M``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import yaml

from protocols.formations import FormationKind, generate
from protocols.mission import load_mission
from protocols.world import Circle, Obstacle, Segment
from tests.support.obstacle_fields import KeepClear, random_obstacles

TEMPLATE = Path(__file__).resolve().parents[2] / "missions" / "paper-s3-case2-gap.yaml"
START_M = (50.0, 75.0)
GOAL_M = (50.0, 40.0)
HEADING_DEG = -90.0
ALTITUDE_M = 5.0
CORRIDOR_CLEARANCE_M = 2.5  # from the route's centre line: a 1 m margin leaves a 3 m wide lane
SLOT_CLEARANCE_M = 3.0  # from every vehicle's start and goal position
WALL_THICKNESS_M = 0.2


def slot_positions(
    kind: FormationKind, count: int, spacing_m: float, leader_m: tuple[float, float]
) -> np.ndarray:
    """ENU positions (count, 2) of the formation's slots with the leader at ``leader_m``."""
    offsets = generate(kind, count, spacing_m, math.radians(HEADING_DEG))
    return offsets[:, :2] + np.asarray(leader_m)


def random_field(
    rng: np.random.Generator, kind: FormationKind, count: int, spacing_m: float, obstacles: int
) -> list[Obstacle]:
    """``obstacles`` circles and walls beside the route, none closer than the clearances above."""
    depth_m = float(np.ptp(slot_positions(kind, count, spacing_m, START_M)[:, 1]))
    corridor = np.array([[START_M[0], y] for y in np.linspace(GOAL_M[1], START_M[1] + depth_m, 200)])
    slots = np.vstack(
        [slot_positions(kind, count, spacing_m, START_M), slot_positions(kind, count, spacing_m, GOAL_M)]
    )
    return random_obstacles(
        rng,
        obstacles,
        x_m=(START_M[0] - 12.0, START_M[0] + 12.0),
        y_m=(GOAL_M[1] + 5.0, START_M[1] - 5.0),
        circle_share=0.6,
        radius_m=(1.5, 4.0),
        half_length_m=(1.5, 4.0),
        thickness_m=WALL_THICKNESS_M,
        keep_clear=[KeepClear(corridor, CORRIDOR_CLEARANCE_M), KeepClear(slots, SLOT_CLEARANCE_M)],
    )


def _obstacle_entry(obstacle: Obstacle) -> dict:
    if isinstance(obstacle, Circle):
        return {
            "kind": "circle",
            "center_m": _floats(obstacle.center_m),
            "radius_m": float(obstacle.radius_m),
        }
    assert isinstance(obstacle, Segment)
    return {
        "kind": "segment",
        "start_m": _floats(obstacle.start_m),
        "end_m": _floats(obstacle.end_m),
        "thickness_m": float(obstacle.thickness_m),
    }


def _floats(values: Iterable[float]) -> list[float]:
    return [round(float(v), 3) for v in values]


def write_mission(
    target: Path,
    name: str,
    kind: FormationKind,
    count: int,
    *,
    spacing_m: float,
    obstacles: list[Obstacle],
) -> Path:
    """Write the field as a mission file at ``target`` (from the case-2 template) and validate it.

    The vehicles start in formation ``kind`` (F1 the leader), switch to a single file of the same
    spacing where the planner says so, and fly to ``GOAL_M`` at the template's cruise speed.
    """
    document = yaml.safe_load(TEMPLATE.read_text())
    names = [f"F{i}" for i in range(1, count + 1)]
    starts = slot_positions(kind, count, spacing_m, START_M)
    document["swarm"] = name
    document["vehicles"] = [
        {
            "system_id": i + 1,
            "name": names[i],
            "role": "leader" if i == 0 else "follower",
            "initial_position_m": [*_floats(starts[i]), 0.0],
        }
        for i in range(count)
    ]
    document["formations"] = {
        kind: {"kind": kind, "spacing_m": spacing_m, "heading_deg": HEADING_DEG, "slots": names},
        "line": {"kind": "line", "spacing_m": spacing_m, "heading_deg": HEADING_DEG, "slots": names},
    }
    document["default_formation"] = kind
    document["obstacles"] = [_obstacle_entry(o) for o in obstacles]
    document["reference"]["goal_m"] = [*GOAL_M, ALTITUDE_M]
    document["reference"]["climb_altitude_m"] = ALTITUDE_M
    document["outputs"] = {"directory": str(target.parent / name), "plots": False}
    target.write_text(yaml.safe_dump(document, sort_keys=False))
    load_mission(target)
    return target
