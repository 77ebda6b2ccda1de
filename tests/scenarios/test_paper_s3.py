"""Paper scenario 3, cases 1-3 (topology switching around obstacles) over the real path.

Each case flies its mission file with the SITL subprocess, sockets, zenoh and lockstep, and is
judged from what the logs say (``metrics.json`` computed from the tlogs, and the tlogs themselves):
no collision, the obstacle margin and the minimum separation kept at all times (transitions
included), the goal reached, and the switches of the paper's account. The missions fly at 1 m/s,
so a case is 65-100 s of simulated time (about 30 s of wall time each here).
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.results.telemetry import read_tlog
from gcs.run.supervisor import RunResult
from tests.scenarios.conftest import Flight, assert_passed_safely

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

CASES = ("case1", "case2", "case3")
GOAL_RADIUS_M = 0.5


@pytest.fixture(scope="module")
def case1(fly: Flight) -> RunResult:
    return fly("paper-s3-case1-split")


@pytest.fixture(scope="module")
def case2(fly: Flight) -> RunResult:
    return fly("paper-s3-case2-gap")


@pytest.fixture(scope="module")
def case3(fly: Flight) -> RunResult:
    return fly("paper-s3-case3-gap-wall")


def _switch(run: RunResult, to: str, after_s: float = 0.0) -> dict:
    return next(s for s in run.metrics["switches"] if s["to"] == to and s["t_s"] >= after_s)


@pytest.mark.parametrize("case", CASES)
def test_the_swarm_passes_safely_and_reaches_the_goal(request: pytest.FixtureRequest, case: str) -> None:
    run: RunResult = request.getfixturevalue(case)
    assert run.ok, run.reasons
    metrics = run.metrics
    assert_passed_safely(metrics, GOAL_RADIUS_M)
    assert len(metrics["switches"]) >= 2


def test_case_1_splits_into_two_teams_of_two_and_reforms(case1: RunResult) -> None:
    metrics = case1.metrics
    split = next(e for e in metrics["epochs"] if len(e["teams"]) == 2)
    assert next(s for s in metrics["switches"] if s["teams"] == 2)["duration_s"] is not None
    assert sorted(len(members) for members in split["teams"].values()) == [2, 2]
    for team, members in split["teams"].items():
        assert split["leaders"][team] in members
    last = metrics["epochs"][-1]
    assert last["formation"] == "diamond" and len(last["teams"]) == 1
    assert last["start_s"] > split["start_s"]
    assert last["converged_at_s"] is not None


def test_case_2_line_through_the_gap_and_back(case2: RunResult) -> None:
    metrics = case2.metrics
    to_line = _switch(case2, "line")
    back = _switch(case2, "diamond", to_line["t_s"])
    # The paper's 5 s transition is 5 m of the leader's travel (the planner's model, which the flight
    # clocks by that travel); the line is taken as the path begins, and from rest the leader needs
    # 6 s for those 5 m (5.8 s measured; 4.7 s when transitions were clocked by time).
    assert to_line["from"] == "diamond" and to_line["duration_s"] <= 6.0
    assert back["duration_s"] <= 10.0
    line = next(e for e in metrics["epochs"] if e["formation"] == "line")
    # The line's 10 m spacing held through the gap: every slot within 0.1 m once formed.
    assert line["steady_peak_m"] <= 0.1


def test_case_3_holds_the_line_past_the_wall(case3: RunResult) -> None:
    run = case3
    to_line = _switch(run, "line")
    back = _switch(run, "diamond", to_line["t_s"])
    leader = read_tlog(run.out_dir / "vehicle-1.tlog")
    at_switch = leader.pos_enu_m[np.searchsorted(leader.t_s, back["t_s"])]
    wall_y_m = 35.0
    assert at_switch[1] < wall_y_m  # the leader is past the wall when the diamond comes back
    assert back["duration_s"] <= 10.0
    assert run.metrics["epochs"][-1]["formation"] == "diamond"
