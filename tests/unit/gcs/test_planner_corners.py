"""A corner with no obstacle near makes no switch; a switch made for an obstacle is held past it.

Issue 11: across the corner of a user's route the obstacle came within detection range, so the
planner switched grid -> line at 2 m, came back to the grid at 7 m (its look-ahead along the path
was clear) and switched again at 12 m for the same obstacle.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from gcs.core.obstacle_field import ObstacleField
from gcs.core.plan import Plan
from gcs.core.plan_check import check_plan
from gcs.core.planner import plan_mission
from gcs.core.planner_mission import planner_config_from_mission
from protocols.mission import load_mission

MISSION = Path(__file__).resolve().parents[2] / "scenarios/missions/ring-grid-turn.yaml"


def _plan() -> tuple[Plan, float, float]:
    """The plan, where its nominal formation alone would first break, and the detection range."""
    mission = load_mission(MISSION)
    config = planner_config_from_mission(mission)
    plan = plan_mission(config, mission.obstacles).plan
    assert plan is not None
    nominal = replace(plan, phases=plan.phases[:1])
    s_m = np.arange(0.0, 60.0, config.sample_step_m)
    check = check_plan(nominal, ObstacleField.from_obstacles(mission.obstacles), s_m)
    broken = check.first_violation(plan.sysids, config.clearance_m, config.min_separation_m)
    assert broken is not None
    return plan, broken.s_m, config.detection_range_m


def _departures(plan: Plan) -> list[tuple[float, float]]:
    """Each departure from the nominal formation: where it is left, and where it is back."""
    nominal = plan.phases[0].formation
    out, left = [], None
    for phase in plan.phases[1:]:
        if phase.formation != nominal and left is None:
            left = phase.trigger_s_m
        elif phase.formation == nominal and left is not None:
            out.append((left, phase.trigger_s_m))
            left = None
    return out


def test_the_switch_waits_until_the_obstacle_is_within_detection_range_along_the_path() -> None:
    plan, broken_s_m, detection_m = _plan()
    # The corner is at 20 m; the obstacle is in sight across it from 2 m on, 28 m before it.
    ((left_s_m, _),) = _departures(plan)
    assert broken_s_m - detection_m <= left_s_m < broken_s_m


def test_the_avoiding_topology_is_held_past_the_place_it_was_needed() -> None:
    plan, broken_s_m, _ = _plan()
    ((left_s_m, back_s_m),) = _departures(plan)
    assert back_s_m >= broken_s_m
    assert back_s_m - left_s_m > 2 * plan.transition_m
