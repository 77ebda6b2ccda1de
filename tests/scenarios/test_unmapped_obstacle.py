"""An obstacle that is not on the map appears in the swarm's way in flight: the swarm holds, then
re-plans around it, or lands where it is when it cannot, and says so.

Scenario 1's diamond flies north. Judged from the run's outcomes and its metrics.json, which come
from the logged telemetry.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.scenarios.conftest import Flight, assert_passed_safely, edited_mission

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

DETECTION_RANGE_M = 4.0


def _unmapped_obstacles(document: dict) -> None:
    """Two obstacles off the map on the way to (0, 10, 10): one beside the path (detected by the
    right-hand follower, clear of the planned flight: the swarm flies on) and one just short of
    the goal (detected by the leader 4 m ahead, across the path; no plan can end within the margin
    of it, so the swarm lands)."""
    document["unmapped_obstacles"] = [
        {"kind": "circle", "center_m": [5.0, 3.0], "radius_m": 0.5},  # beside F3's path, 2.5 m off it
        {"kind": "circle", "center_m": [0.0, 9.0], "radius_m": 0.5},  # across the leader's path
    ]
    document["planner"] = {"detection_range_m": DETECTION_RANGE_M}
    document["safety"]["hold_s"] = 3.0
    document["outputs"]["plots"] = False


def test_blocking_unmapped_obstacle_makes_the_swarm_hold_and_land_reporting_it(
    fly: Flight, tmp_path: Path
) -> None:
    result = fly(edited_mission("paper-s1-diamond", tmp_path / "unmapped.yaml", _unmapped_obstacles))
    assert not result.ok
    detected = [o for o in result.outcomes.values() if o.detected]
    assert [o.sysid for o in detected] == [1], result.outcomes  # the leader saw the blocking one
    assert "unmapped obstacle 1 (circle at (0, 9) m" in detected[0].reason
    assert any("held" in r and "not" in r and "goal" in r for r in result.reasons), result.reasons
    assert not any("unmapped obstacle 0" in r for r in result.reasons), result.reasons
    for outcome in result.outcomes.values():
        assert outcome.status == "held", outcome
        assert outcome.landed, outcome  # disarmed on the ground
        assert outcome.hold_t_us is not None and outcome.hold_t_us - detected[0].hold_t_us <= 40_000

    metrics = result.metrics
    assert metrics["hold_s"] == pytest.approx(detected[0].hold_t_us / 1e6)
    assert metrics["collisions"]["count"] == 0
    assert metrics["obstacles"]["min_clearance_m"] >= 1.0  # the margin, unmapped obstacles included
    assert metrics["separation"]["min_m"] >= 1.0
    # Held short of the obstacle: the leader ended where it stopped, about 4 m short of the goal.
    assert metrics["goal"]["error_m"] > 3.0
    assert metrics["formation"]["steady_state_peak_m"] < 0.1  # the formation held together


def _no_plots(document: dict) -> None:
    document["outputs"]["plots"] = False


def test_the_swarm_re_plans_around_an_unmapped_obstacle_and_reaches_the_goal(
    fly: Flight, tmp_path: Path
) -> None:
    # missions/unmapped-obstacle.yaml: a pole off the map across a 24 m leg, seen 6 m ahead.
    mission = edited_mission("unmapped-obstacle", tmp_path / "re-plan.yaml", _no_plots)
    result = fly(mission)
    assert result.ok, result.reasons
    metrics = result.metrics
    switches = metrics["switches"]
    assert switches[0]["cause"].startswith("hold: vehicle 1 (L): unmapped obstacle 0")
    assert switches[0]["t_s"] == metrics["hold_s"]
    assert switches[1]["cause"] == "re-planned from the hold with 1 more obstacle on the map"
    assert switches[1]["t_s"] == pytest.approx(metrics["hold_s"] + 3.0)
    assert [s["to"] for s in switches[2:]] == ["line", "diamond"]  # single file past it, then back
    assert_passed_safely(metrics, goal_radius_m=0.2)
    # The hold, the re-plan and the epochs agents announce replay exactly in lockstep.
    again = fly(mission)
    assert (again.out_dir / "metrics.json").read_bytes() == (result.out_dir / "metrics.json").read_bytes()


def _waypoints_with_a_pole_on_the_second_leg(document: dict) -> None:
    """The same diamond on a route of three legs (north, east, north), the pole on the east leg."""
    document["reference"].pop("goal_m")
    document["reference"]["waypoints_m"] = [[0, 10, 10], [14, 10, 10], [14, 24, 10]]
    document["unmapped_obstacles"] = [{"kind": "circle", "center_m": [8, 10], "radius_m": 1.5}]
    document["safety"]["geofence"] = {"min_m": [-20, -20, 0], "max_m": [40, 40, 25]}
    document["timing"]["time_limit_s"] = 200
    document["outputs"]["plots"] = False


def test_a_waypoint_route_is_re_planned_through_the_waypoints_not_yet_reached(
    fly: Flight, tmp_path: Path
) -> None:
    """Held on its second leg, the swarm re-plans from the hold through the last two waypoints (the
    first, passed, is left out) and reaches the goal; before, a waypoint mission landed where it held."""
    result = fly(
        edited_mission("unmapped-obstacle", tmp_path / "legs.yaml", _waypoints_with_a_pole_on_the_second_leg)
    )
    assert result.ok, result.reasons
    switches = result.metrics["switches"]
    assert switches[0]["cause"].startswith("hold: ") and "unmapped obstacle 0" in switches[0]["cause"]
    assert switches[1]["cause"] == "re-planned from the hold with 1 more obstacle on the map"
    assert_passed_safely(result.metrics, goal_radius_m=0.2)
    assert result.metrics["goal"]["target_enu_m"] == [14.0, 24.0, 10.0]
