"""The run's verdict (gcs/run/verdict.py) on metrics.json contents whose answer is known."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from gcs.run.verdict import judge
from protocols.mission import Mission, load_mission

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


@pytest.fixture(scope="module")
def case2() -> Mission:
    return load_mission(MISSIONS / "paper-s3-case2-gap.yaml")  # margin 1 m, separation 2 m, goal 0.5 m


def _epoch(number: int, formation: str, start: float, end: float, **fields: object) -> dict:
    base = {
        "epoch": number,
        "formation": formation,
        "start_s": start,
        "end_s": end,
        "converged_at_s": start + 2.0,
        "steady_peak_m": 0.05,
        "steady_peak_t_s": start + 3.0,
        "steady_peak_sysid": 2,
    }
    return {**base, **fields}


GOOD = {
    "formation": {"threshold_m": 0.1},
    "epochs": [
        _epoch(0, "diamond", 5.0, 12.0),
        _epoch(1, "line", 12.0, 49.0),
        _epoch(2, "diamond", 49.0, 61.0),
    ],
    "separation": {"min_m": 8.9, "t_s": 30.0, "pair": [2, 3], "required_m": 2.0, "below_minimum": []},
    "obstacles": {
        "min_clearance_m": 1.4,
        "t_s": 30.0,
        "sysid": 1,
        "obstacle": 0,
        "margin_m": 1.0,
        "below_margin": [],
    },
    "collisions": {"count": 0, "events": []},
    "goal": {"target_enu_m": [50, 30, 5], "leader": 1, "at_s": 61.0, "error_m": 0.1},
}


def _with(**changes: object) -> dict:
    metrics = copy.deepcopy(GOOD)
    for path, value in changes.items():
        section, _, key = path.partition("__")
        if key:
            metrics[section][key] = value
        else:
            metrics[section] = value
    return metrics


def test_a_flight_within_every_limit_passes(case2: Mission) -> None:
    assert judge(GOOD, case2) == []


def test_every_clearance_breach_is_named_with_vehicle_obstacle_and_time(case2: Mission) -> None:
    breaches = [
        {"sysid": 3, "obstacle": 1, "from_s": 20.0, "to_s": 22.4, "min_m": 0.85, "t_s": 21.0},
        {"sysid": 4, "obstacle": 0, "from_s": 30.0, "to_s": 30.5, "min_m": 0.94, "t_s": 30.2},
    ]
    reasons = judge(_with(obstacles__below_margin=breaches, obstacles__min_clearance_m=0.85), case2)
    assert reasons == [
        "clearance: F3 (system id 3) came 0.85 m from obstacle 1 (circle) at t=21.00 s (below the obstacle "
        "margin 1 m from 20.00 to 22.40 s)",
        "clearance: F4 (system id 4) came 0.94 m from obstacle 0 (circle) at t=30.20 s (below the obstacle "
        "margin 1 m from 30.00 to 30.50 s)",
    ]


def test_a_separation_breach_names_the_pair_and_the_time(case2: Mission) -> None:
    breach = {"pair": [2, 4], "from_s": 40.0, "to_s": 41.0, "min_m": 0.89, "t_s": 40.5}
    (reason,) = judge(_with(separation__below_minimum=[breach], separation__min_m=0.89), case2)
    assert reason.startswith(
        "separation: F2 (system id 2) and F4 (system id 4) came 0.89 m apart at t=40.50 s"
    )


def test_older_metrics_without_breach_lists_are_judged_from_their_minima(case2: Mission) -> None:
    metrics = _with(separation__min_m=1.2, obstacles__min_clearance_m=0.5)
    del metrics["separation"]["below_minimum"], metrics["obstacles"]["below_margin"]
    reasons = judge(metrics, case2)
    assert [r.split(":")[0] for r in reasons] == ["clearance", "separation"]
    assert "F1 (system id 1) came 0.50 m from obstacle 0" in reasons[0]


def test_collisions_and_a_missed_goal_are_named(case2: Mission) -> None:
    events = [{"t_s": 33.0, "sysid": 2, "severity": 2, "text": "crashed into obstacle"}]
    metrics = _with(collisions={"count": 1, "events": events}, goal__error_m=8.0)
    reasons = judge(metrics, case2)
    assert reasons[0] == "collision: F2 (system id 2) reported 'crashed into obstacle' at t=33.00 s"
    assert reasons[1].startswith("goal: the leader F1 (system id 1) ended 8.00 m from it at t=61.00 s")
    assert "acceptance_radius_m 0.5 m" in reasons[1]


def test_a_formation_that_never_converged_fails_naming_its_worst_vehicle(case2: Mission) -> None:
    epochs = [_epoch(0, "v", 5.0, 60.0, converged_at_s=None, steady_peak_m=12.0, steady_peak_sysid=3)]
    (reason,) = judge(_with(epochs=epochs), case2)
    assert reason.startswith("formation: epoch 0 (v, 5.00 to 60.00 s) never converged to within 0.1 m")
    assert "F3 (system id 3) was 12.00 m from its slot" in reason


def test_a_formed_formation_beyond_the_bound_fails_and_stages_are_not_held_to_convergence(
    case2: Mission,
) -> None:
    epochs = [
        _epoch(0, "diamond", 5.0, 12.0),
        _epoch(1, "line stage 1/2", 12.0, 17.0, converged_at_s=None, steady_peak_m=3.0),
        _epoch(2, "line", 17.0, 49.0, steady_peak_m=0.5 + 0.2, steady_peak_t_s=40.0),
    ]
    (reason,) = judge(_with(epochs=epochs), case2)
    assert reason == (
        "formation: in epoch 2 (line, 17.00 to 49.00 s), once formed, F2 (system id 2) was 0.70 m from "
        "its slot at t=40.00 s, beyond safety.max_formation_error_m 0.5 m"
    )


def test_an_epoch_replaced_within_a_transition_is_not_held_to_convergence(case2: Mission) -> None:
    epochs = [
        _epoch(0, "split", 5.0, 43.5),
        _epoch(1, "merged", 43.5, 43.52, converged_at_s=None, steady_peak_m=0.3),
        _epoch(2, "diamond", 43.52, 60.0),
    ]
    assert judge(_with(epochs=epochs), case2) == []
    last = [*epochs[:2], _epoch(2, "diamond", 43.52, 46.0, converged_at_s=None, steady_peak_m=0.6)]
    (reason,) = judge(_with(epochs=last), case2)
    assert reason.startswith("formation: epoch 2 (diamond, 43.52 to 46.00 s) never converged")


def test_an_epoch_shorter_than_a_transition_and_the_hold_is_not_held_to_convergence(
    case2: Mission,
) -> None:
    """A formation held for exactly one transition (5 s; the planner's grid -> line -> grid at a
    corner) cannot converge and hold 2 s before it is replaced; one held longer than both can."""
    for length_s, judged in (
        (5.0, False),
        (6.98, False),
        (7.0, True),
    ):
        epochs = [
            _epoch(0, "grid", 5.0, 20.0),
            _epoch(1, "line", 20.0, 20.0 + length_s, converged_at_s=None, steady_peak_m=0.8),
            _epoch(2, "grid", 20.0 + length_s, 60.0),
        ]
        reasons = judge(_with(epochs=epochs), case2)
        assert bool(reasons) is judged, (length_s, reasons)
        assert all("epoch 1 (line" in r and "never converged" in r for r in reasons)


def test_an_epoch_whose_transition_outlasts_it_is_not_held_to_convergence(case2: Mission) -> None:
    """A merge whose transition, clocked by a leader slowed at a corner, runs to the next switch
    (9.2 s) is a step of a change; the same epoch settled 3 s before its end is judged."""
    for settled_s, judged in ((92.1, False), (89.1, True)):
        epochs = [
            _epoch(0, "split", 5.0, 82.88),
            _epoch(1, "merged", 82.88, 92.1, converged_at_s=None, steady_peak_m=5.46, settled_s=settled_s),
            _epoch(2, "v", 92.1, 120.0),
        ]
        assert bool(judge(_with(epochs=epochs), case2)) is judged


def test_a_formation_that_never_met_the_threshold_but_held_the_bound_passes(case2: Mission) -> None:
    """Strong turbulence: a safe formation that never stays below 0.1 m for 2 s keeps the mission's
    own bound over its second half, and passes; beyond the bound it fails, naming who and when."""
    shaken = [_epoch(0, "line", 5.0, 60.0, converged_at_s=None, steady_peak_m=0.19)]
    assert judge(_with(epochs=shaken), case2) == []
    (reason,) = judge(_with(epochs=[{**shaken[0], "steady_peak_m": 0.55, "steady_peak_t_s": 40.0}]), case2)
    assert reason == (
        "formation: epoch 0 (line, 5.00 to 60.00 s) never converged to within 0.1 m; in its second half "
        "F2 (system id 2) was 0.55 m from its slot at t=40.00 s, beyond safety.max_formation_error_m 0.5 m"
    )


def test_a_vehicle_flying_alone_has_no_formation_to_converge(case2: Mission) -> None:
    """One vehicle (or teams of one): no follower error exists, so 'never converged' is no breach."""
    alone = _epoch(0, "single", 5.0, 40.0, converged_at_s=None, steady_peak_m=None, teams={"0": [1]})
    assert not any("formation" in r for r in judge({"epochs": [alone]}, case2))
    pair = _epoch(0, "pair", 5.0, 40.0, converged_at_s=None, steady_peak_m=None, teams={"0": [1, 2]})
    assert any("never converged" in r for r in judge({"epochs": [pair]}, case2))
