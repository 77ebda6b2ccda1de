"""Missions written the way a user would (tests/scenarios/missions/), flown over the real path and
judged from their logs by the run's verdict (gcs/run/verdict.py): each keeps its own limits."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.run.verdict import judge
from protocols.mission import load_mission
from tests.scenarios.conftest import Flight

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

MISSIONS = Path(__file__).resolve().parent / "missions"


def test_a_climbing_route_past_an_obstacle_reaches_its_goal_altitude(fly: Flight) -> None:
    """6 m -> 14 m through a waypoint with an obstacle plan: it flew at 6 m, 8 m short of the goal."""
    path = MISSIONS / "climb-past-obstacle.yaml"
    run = fly(path)
    assert run.ok, run.reasons
    assert run.metrics["goal"]["error_m"] <= 0.05
    assert judge(run.metrics, load_mission(path)) == []
