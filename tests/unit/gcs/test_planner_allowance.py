"""The planner keeps a tracking allowance on top of the obstacle margin (issue 11, class 5: plans
hugging the inflated boundary at 1.06 m were flown at 0.85 m against a 1 m margin)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from gcs.core.planner import plan_mission
from gcs.core.planner_mission import TRACKING_ALLOWANCE_M, planner_config_from_mission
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
