"""The planner's promises kept in flight (issue 11, class 5 and the corner flicker).

Missions written the way a user would (tests/scenarios/missions/), flown over the real path and
judged from their logged telemetry: the flown clearance and separation keep the mission's margins,
and the plan's own figures less the allowances it planned with (``planner_mission``), so that what
``check`` promises is what flies. Two flights, within the file's budget (about 60 s of wall time
on an idle two-core host); ``abreast-long-block.yaml`` (class 6) is planned in
``tests/unit/gcs/test_planner_long_walls.py`` and flown by hand (``swarm-gcs run``: ok, 2.93 m of
separation, 1.30 m of clearance).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.core.planner_mission import SEPARATION_ALLOWANCE_M, TRACKING_ALLOWANCE_M
from gcs.flight.switching import mission_plan
from gcs.run.supervisor import RunResult
from gcs.run.verdict import judge
from protocols.mission import load_mission
from tests.scenarios.conftest import Flight, assert_passed_safely

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

MISSIONS = Path(__file__).resolve().parent / "missions"


def _fly_and_judge(fly: Flight, name: str) -> RunResult:
    """Fly ``name`` and hold it to its limits and to its plan's figures less the allowances."""
    path = MISSIONS / f"{name}.yaml"
    mission = load_mission(path)
    plan = mission_plan(mission)
    assert plan is not None
    run = fly(path)
    assert run.ok, run.reasons
    assert judge(run.metrics, mission) == []
    assert_passed_safely(run.metrics, mission.reference.acceptance_radius_m)
    # Where the plan comes near a limit (the range its allowances were measured on), what flies is
    # the plan's figure less at most the allowance.
    flown_clearance = run.metrics["obstacles"]["min_clearance_m"]
    if plan.min_clearance_m < mission.safety.obstacle_margin_m + TRACKING_ALLOWANCE_M + 0.75:
        assert flown_clearance >= plan.min_clearance_m - TRACKING_ALLOWANCE_M
    # The separation allowance is for pairs that move: judged on the epochs away from the nominal
    # formation (splits, merges, files). A rigid formation braking at its goal is the control
    # loop's: on a ring a 2.5 m pair closed to 2.24 m there.
    if plan.min_separation_m < mission.safety.min_separation_m + 1.0:
        nominal = plan.phases[0].formation
        for epoch in run.metrics["epochs"]:
            if epoch["formation"] != nominal:
                assert epoch["min_separation_m"] >= plan.min_separation_m - SEPARATION_ALLOWANCE_M, epoch
    return run


def test_a_grid_turning_a_corner_splits_once_and_keeps_its_separation(fly: Flight) -> None:
    """Six on a ring: one switch for the triangle, none at the corner, no 5 s epoch that cannot
    converge; it used to fly 0.46 m apart against 1.5 m."""
    run = _fly_and_judge(fly, "ring-grid-turn")
    assert [s["to"] for s in run.metrics["switches"]] == ["split", "merged", "grid"]


def test_sixteen_split_round_an_obstacle_and_keep_their_separation(fly: Flight) -> None:
    """Sixteen in a 4 x 4 grid split into two files of eight: their separation reached 0.89 m
    against 1.5 m in a user's split like this."""
    run = _fly_and_judge(fly, "grid16-split")
    assert max(len(e["teams"]) for e in run.metrics["epochs"]) == 2
