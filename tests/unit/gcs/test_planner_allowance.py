"""The planner keeps a tracking allowance on top of the obstacle margin (issue 11, class 5: plans
hugging the inflated boundary at 1.06 m were flown at 0.85 m against a 1 m margin), and a
separation allowance for pairs whose relative position changes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gcs.core.obstacle_field import ObstacleField
from gcs.core.plan_check import check_plan
from gcs.core.planner import plan_mission
from gcs.core.planner_mission import (
    SEPARATION_ALLOWANCE_M,
    TRACKING_ALLOWANCE_M,
    planner_config_from_mission,
)
from gcs.core.topology_switch import stage_transition
from protocols.mission import load_mission

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize(
    "path",
    [
        ROOT / "missions" / "paper-s3-case1-split.yaml",
        ROOT / "tests/scenarios/missions/climb-past-obstacle.yaml",
    ],
)
def test_every_plan_keeps_the_margin_plus_the_tracking_allowance(path: Path) -> None:
    mission = load_mission(path)
    config = planner_config_from_mission(mission)
    assert config.tracking_allowance_m == TRACKING_ALLOWANCE_M
    plan = plan_mission(config, mission.obstacles).plan
    assert plan.min_clearance_m >= mission.safety.obstacle_margin_m + TRACKING_ALLOWANCE_M - 1e-6
    # Without the allowance the same plan hugs the margin (1.05 m in S3 case 1).
    bare = plan_mission(replace(config, tracking_allowance_m=0.0), mission.obstacles).plan
    assert bare.min_clearance_m < mission.safety.obstacle_margin_m + TRACKING_ALLOWANCE_M


def test_pairs_that_move_keep_the_separation_plus_its_allowance() -> None:
    """A transition, a file turning a corner, a split: pairs whose relative position changes are
    flown less exactly (a user's split planned at 1.64 m flew 1.34 m against 1.5 m), so the plan
    keeps them the allowance above the minimum; rigid pairs keep the minimum alone. At twice the
    mission's allowance, so that it changes this plan (its moving pairs are 1.71 m apart)."""
    allowance_m = 0.3
    path = ROOT / "tests/scenarios/missions/grid16-split.yaml"
    mission = load_mission(path)
    config = planner_config_from_mission(mission)
    assert config.separation_allowance_m == SEPARATION_ALLOWANCE_M > 0.0
    config = replace(config, separation_allowance_m=allowance_m)
    field = ObstacleField.from_obstacles(mission.obstacles)
    plan = plan_mission(config, mission.obstacles).plan
    s_m = np.arange(0.0, plan.phases[-1].trigger_s_m + 2 * plan.transition_m, config.sample_step_m)
    check = check_plan(plan, field, s_m)
    assert np.min(check.moving_separation_m) >= config.moving_separation_m - 1e-9
    assert np.min(check.separation_m) >= config.min_separation_m - 1e-9
    # Without an allowance this mission is planned with moving pairs 1.71 m apart.
    bare = plan_mission(replace(config, separation_allowance_m=0.0), mission.obstacles).plan
    assert np.min(check_plan(bare, field, s_m).moving_separation_m) < 1.8


def test_staged_moves_keep_the_allowance_only_for_pairs_that_move() -> None:
    still = np.array([[0.0, 0.0], [0.0, -1.6]])  # 1.6 m apart, neither moves: allowed at 1.5 m
    old = np.vstack([still, [[-10.0, 0.0]]])
    near = np.vstack([still, [[-1.7, 0.0]]])  # the mover ends 1.7 m from the leader
    assert stage_transition(old, near, 1.5) is not None
    assert stage_transition(old, near, 1.5, moving_separation_m=1.8) is None
    far = np.vstack([still, [[-1.9, 0.0]]])
    assert stage_transition(old, far, 1.5, moving_separation_m=1.8) is not None
