"""Property tests of the planner over seeded random obstacle fields (circles and walls).

Solvable fields are solvable by construction: every obstacle keeps clear of a straight corridor
from start to goal, wide enough for a single file, so some plan always exists; the planner must
find one that is collision-free with the margin, keeps the separation (transitions included),
reaches the goal and ends in the nominal formation. Unsolvable fields enclose the goal.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.core.planner import PlannerConfig, plan_mission
from protocols.world import Circle
from tests.support.obstacle_fields import KeepClear, random_obstacles
from tests.unit.gcs.test_planner import (
    _assert_reaches_goal_in_nominal,
    _assert_safe,
    _assert_topologies_valid,
)

START = (0.0, 0.0)
GOAL = (0.0, -150.0)
FORMATIONS = {
    4: ((0.0, 0.0), (10.0, 10.0), (0.0, 20.0), (-10.0, 10.0)),  # the paper's diamond, flying south
    6: ((0.0, 0.0), (-8.0, 8.0), (8.0, 8.0), (-16.0, 16.0), (16.0, 16.0), (0.0, 16.0)),  # a wedge
}


def _config(count: int) -> PlannerConfig:
    return PlannerConfig(
        sysids=tuple(range(1, count + 1)),
        leader=1,
        start_enu_m=START,
        goal_enu_m=GOAL,
        altitude_m=5.0,
        nominal_offsets_m=FORMATIONS[count],
        spacing_m=8.0,
        min_separation_m=2.0,
        safety_margin_m=1.0,
        vehicle_radius_m=0.0,
        detection_range_m=25.0,
        look_ahead_m=10.0,
        cruise_speed_mps=1.0,
        nominal_name="nominal",
    )


def _random_field(rng: np.random.Generator) -> list:
    """5 to 10 circles and walls in the middle of the route, all at least 2 m from the straight corridor."""
    corridor = np.array([[0.0, y] for y in np.linspace(GOAL[1], START[1], 301)])
    return random_obstacles(
        rng,
        int(rng.integers(5, 11)),
        x_m=(-25.0, 25.0),
        y_m=(-110.0, -35.0),
        circle_share=0.7,
        radius_m=(2.0, 6.0),
        half_length_m=(2.0, 6.0),
        thickness_m=0.2,
        keep_clear=[KeepClear(corridor, 2.0)],
    )


@pytest.mark.parametrize("count", [4, 6])
@pytest.mark.parametrize("seed", range(15))
def test_random_solvable_fields_are_planned_safely(count: int, seed: int) -> None:
    obstacles = _random_field(np.random.default_rng(1000 * count + seed))
    config = _config(count)
    result = plan_mission(config, obstacles)
    assert result.feasible, result.problem
    _assert_topologies_valid(result.plan)
    _assert_reaches_goal_in_nominal(result.plan, config)
    _assert_safe(result.plan, config, obstacles, step_m=0.2)


@pytest.mark.parametrize("seed", range(10))
def test_random_enclosed_goals_are_refused(seed: int) -> None:
    rng = np.random.default_rng(seed)
    count = int(rng.integers(10, 20))
    ring_radius = rng.uniform(6.0, 15.0)
    angles = np.linspace(0.0, 2 * np.pi, count, endpoint=False) + rng.uniform(0, np.pi)
    gap = 2 * np.pi * ring_radius / count
    ring = [
        Circle(
            center_m=(GOAL[0] + ring_radius * np.cos(a), GOAL[1] + ring_radius * np.sin(a)),
            radius_m=0.6 * gap + 1.0,
        )
        for a in angles
    ]
    result = plan_mission(_config(4 + 2 * (seed % 2)), ring)
    assert not result.feasible
    assert result.problem.startswith("no feasible path: ")
