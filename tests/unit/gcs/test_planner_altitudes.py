"""Waypoint altitudes kept in obstacle plans (3-D legs), from a user's climbing route past an obstacle.

Issue 11, class 7: a 6 m -> 14 m route with an obstacle plan flew at 6 m and missed its goal by 8 m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.core.plan import path_altitude_m
from gcs.flight.plan import NOMINAL_START_T_US
from gcs.flight.program import FlightProgram
from gcs.flight.switching import mission_plan
from protocols.mission import load_mission

MISSION = Path(__file__).resolve().parents[2] / "scenarios" / "missions" / "climb-past-obstacle.yaml"


@pytest.fixture(scope="module")
def program() -> FlightProgram:
    mission = load_mission(MISSION)
    return FlightProgram.build(mission, mission_plan(mission), NOMINAL_START_T_US)


def test_the_plan_keeps_every_waypoint_at_its_altitude(program: FlightProgram) -> None:
    path = np.asarray(program.schedule.plan.leader_path_enu_m)
    # The waypoint (15, 0, 6) lies on a straight stretch (rounding would drop it): it is kept.
    assert [tuple(p) for p in path] == [(0.0, 0.0, 6.0), (15.0, 0.0, 6.0), (35.0, 0.0, 14.0)]
    assert path_altitude_m(path, [0.0, 10.0, 25.0, 35.0, 50.0]).tolist() == [6.0, 6.0, 10.0, 14.0, 14.0]


def test_the_leader_reference_ends_at_the_goal_altitude(program: FlightProgram) -> None:
    np.testing.assert_allclose(program.flight.cruise.end_pos_enu_m, (35.0, 0.0, 14.0))
    at_goal = program.flight.reference_at(program.flight.land_t_us - program.schedule.period_us)
    assert at_goal.pos_enu_m[2] == pytest.approx(14.0)


def test_a_second_team_flies_at_the_swarm_leaders_altitude(program: FlightProgram) -> None:
    schedule = program.schedule
    split = next(k for k, p in enumerate(schedule.plan.phases) if len(p.leader_of_team) == 2)
    head = schedule.plan.phases[split].leader_of_team[1]
    for t_us in range(schedule.switch_t_us[split], schedule.switch_t_us[split + 1], 1_000_000):
        leader = program.flight.reference_at(t_us).pos_enu_m
        team = schedule.team_reference_at(head, t_us)
        assert team.pos_enu_m[2] == pytest.approx(leader[2], abs=0.02)
    climbing = schedule.team_reference_at(head, schedule.switch_t_us[split + 1] - 2_000_000)
    assert climbing.vel_enu_mps[2] > 0.1  # climbing with the leader on the second leg
