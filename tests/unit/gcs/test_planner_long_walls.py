"""The planner on long walls and blocks: a wall far longer than the route is an ordinary field and
plans, and a block lying along the route is passed by a split.

The field that once kept ``plan_mission`` busy for minutes: a 1,100 m wall across a 35 m route
(the generality scenario's geometry), so that the leader's detour, the second team's virtual wall
and the rollouts are all a thousand metres long. No timing is asserted (pytest's timeout is the
bound); what is asserted is that such fields get a safe plan, or a clear refusal when walls shut
the goal in.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.core.obstacle_field import ObstacleField
from gcs.core.planner import PlannerConfig, plan_mission
from gcs.core.planner_mission import planner_config_from_mission
from protocols.mission import load_mission
from protocols.world import Segment
from tests.unit.gcs.test_planner import (
    _assert_reaches_goal_in_nominal,
    _assert_safe,
    _assert_topologies_valid,
)

MISSIONS = Path(__file__).resolve().parents[2] / "scenarios/missions"
START = (50.0, 75.0)
GOAL = (50.0, 40.0)
WALL_Y_M = 57.0
THICKNESS_M = 0.2


def _config() -> PlannerConfig:
    """The 4-vehicle diamond of the generality scenario, flying south at 1 m/s."""
    return PlannerConfig(
        sysids=(1, 2, 3, 4),
        leader=1,
        start_enu_m=START,
        goal_enu_m=GOAL,
        altitude_m=5.0,
        nominal_offsets_m=((0.0, 0.0), (6.0, 6.0), (-6.0, 6.0), (0.0, 12.0)),
        spacing_m=6.0,
        min_separation_m=2.0,
        safety_margin_m=1.0,
        vehicle_radius_m=0.0,
        detection_range_m=15.0,
        look_ahead_m=10.0,
        cruise_speed_mps=1.0,
        nominal_name="diamond",
    )


def test_a_wall_much_longer_than_the_route_is_planned_around_safely() -> None:
    wall = [Segment(start_m=(-500.0, WALL_Y_M), end_m=(600.0, WALL_Y_M), thickness_m=THICKNESS_M)]
    config = _config()
    result = plan_mission(config, wall)
    assert result.feasible, result.problem
    plan = result.plan
    # The leader goes round the wall's nearer (west) end, more than 1 km in all.
    xs = [p[0] for p in plan.leader_path_enu_m]
    assert min(xs) < -500.0
    _assert_topologies_valid(plan)
    _assert_reaches_goal_in_nominal(plan, config)
    _assert_safe(plan, config, wall, step_m=0.25)


@pytest.mark.parametrize("length_m", [300.0, 1100.0])
def test_a_goal_shut_in_by_long_walls_is_refused_with_the_reason(length_m: float) -> None:
    x, y, half = GOAL[0], GOAL[1], 0.5 * length_m
    corners = [(x - half, y - 3.0), (x + half, y - 3.0), (x + half, y + 3.0), (x - half, y + 3.0)]
    walls = [
        Segment(start_m=a, end_m=b, thickness_m=THICKNESS_M)
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True)
    ]
    result = plan_mission(_config(), walls)
    assert not result.feasible
    assert result.problem.startswith("no feasible path: ")
    assert "leader" in result.problem


def test_a_long_block_along_the_route_is_passed_by_a_split_rejoining_beyond_its_far_end() -> None:
    """Issue 11, class 6: a 21 m line abreast meets a 30 m x 6 m block lying along its route.

    Measured by the block's edges alone, the inner wingmen inside it looked clear, so the second
    team's rejoin point fell inside the block, no split was offered and the swarm squeezed
    through one side in single file. The split now rejoins past the block's far end (x = 50 m)
    at a point clear of it, and the whole plan keeps the clearance."""
    mission = load_mission(MISSIONS / "abreast-long-block.yaml")
    config = planner_config_from_mission(mission)
    plan = plan_mission(config, mission.obstacles).plan
    assert plan is not None
    split = next(p for p in plan.phases if p.formation == "split")
    assert len(split.leader_of_team) == 2
    rejoin = np.asarray(split.team_waypoints_enu_m[1][-1][:2])
    assert rejoin[0] > 50.0
    field = ObstacleField.from_obstacles(mission.obstacles)
    assert field.point_clearance(rejoin[None])[0] >= config.clearance_m
    assert plan.min_clearance_m >= config.clearance_m - 1e-9
    _assert_safe(plan, config, list(mission.obstacles), step_m=0.25)
