"""Missions written the way a user would (tests/scenarios/missions/), flown over the real path and
judged from their logs by the run's verdict (gcs/run/verdict.py): each keeps its own limits."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.results.telemetry import read_tlog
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


def test_a_v_turns_with_its_path_under_rotate_with_heading(fly: Flight) -> None:
    """Without obstacles the formation frame follows the leader's path direction (rate-limited)
    and the vehicles' yaw follows it: north first, east after the corner."""
    path = MISSIONS / "v-north-then-east.yaml"
    run = fly(path)
    assert run.ok, run.reasons
    assert run.metrics["formation"]["steady_state_rms_m"] <= 0.1
    leader = read_tlog(run.out_dir / "vehicle-1.tlog")
    c = read_tlog(run.out_dir / "vehicle-4.tlog")  # the V's left tip: 2 slots back and left
    for t_s, yaw_deg, offset in ((20.0, 90.0, (-5.0, -5.0)), (42.0, 0.0, (-5.0, 5.0))):
        k, j = np.searchsorted(leader.t_s, t_s), np.searchsorted(c.t_s, t_s)
        assert math.degrees(leader.euler_rad[k, 2]) == pytest.approx(yaw_deg, abs=3.0)
        relative = c.pos_enu_m[j, :2] - leader.pos_enu_m[k, :2]
        assert relative == pytest.approx(offset, abs=0.3)
