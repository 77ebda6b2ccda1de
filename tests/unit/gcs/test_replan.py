"""The hold epoch and the re-plan after it: pure, so every agent and the supervisor agree."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.flight.hold import Hold
from gcs.flight.plan import NOMINAL_START_T_US
from gcs.flight.program import FlightProgram
from gcs.flight.replan import hold_epoch, replan
from protocols.mission import Mission

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
PERIOD_US = 20_000


def _mission(edit=None) -> Mission:
    document = yaml.safe_load((MISSIONS / "unmapped-obstacle.yaml").read_text())
    if edit is not None:
        edit(document)
    return Mission.model_validate(document)


def _program(mission: Mission) -> FlightProgram:
    return FlightProgram.build(mission, None, NOMINAL_START_T_US)


def test_the_hold_epoch_follows_the_program_and_switches_after_the_flag_can_reach_everyone() -> None:
    program = _program(_mission())
    t_us = 22_580_000
    hold = hold_epoch(program, t_us, "hold: seen")
    assert hold.epoch == program.next_free_epoch == 1
    assert hold.switch_t_us == t_us + 5 * PERIOD_US  # 4 vehicles: N + 1 steps
    assert hold.cause == "hold: seen" and hold.formation == "diamond"
    assert hold.offsets_enu_m[2] == (-2.0, -2.0, 0.0)
    # The leader's rest point is ahead of its reference at the switch, by half its braking time at speed.
    reference = program.flight.reference_at(hold.switch_t_us)
    rest = np.asarray(hold.team_waypoints_enu_m[0][0])
    assert rest[1] > reference.pos_enu_m[1] and rest[1] - reference.pos_enu_m[1] < 1.0
    np.testing.assert_allclose(rest[[0, 2]], reference.pos_enu_m[[0, 2]], atol=1e-9)


def test_the_re_plan_starts_from_the_hold_with_the_seen_obstacle_on_the_map() -> None:
    program = _program(_mission())
    hold = hold_epoch(program, 22_580_000, "hold: seen")
    resume = Hold.resume_step(program.mission, hold.switch_t_us)
    after = replan(program, hold, resume)
    assert isinstance(after, FlightProgram)
    assert after.first_epoch == hold.epoch + 1 and after.flight.start_t_us == resume
    assert len(after.mission.obstacles) == 1 and not after.mission.unmapped_obstacles
    start = after.mission.vehicle(1).initial_position_m
    np.testing.assert_allclose(start, hold.team_waypoints_enu_m[0][0])
    epochs = after.epochs()
    assert [e.epoch for e in epochs] == list(range(2, 2 + len(epochs)))
    assert epochs[0].cause == "re-planned from the hold with 1 more obstacle on the map"
    assert "line" in [e.formation for e in epochs]
    # The same inputs give the same program (every agent computes it on its own).
    again = replan(program, hold, resume)
    assert isinstance(again, FlightProgram) and again.epochs() == epochs


def test_no_re_plan_when_no_plan_can_end_clear_of_the_obstacle() -> None:
    def pole_at_the_goal(document: dict) -> None:
        document["unmapped_obstacles"] = [{"kind": "circle", "center_m": [0.0, 23.5], "radius_m": 0.3}]

    program = _program(_mission(pole_at_the_goal))
    seen_at = next(
        t
        for t in range(5_000_000, 90_000_000, PERIOD_US)
        if program.flight.reference_at(t).pos_enu_m[1] >= 17.2
    )
    hold = hold_epoch(program, seen_at, "hold: seen")
    reason = replan(program, hold, Hold.resume_step(program.mission, hold.switch_t_us))
    assert isinstance(reason, str)
    assert reason == (
        "from where the swarm holds, the leader's goal (0.0, 24.0, 10.0) is 0.20 m from obstacle 0 "
        "(circle); obstacle_margin_m is 1.0 m"
    )


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"leader_of_team": {0: 1, 1: 3}, "team_of": {1: 0, 2: 0, 3: 1, 4: 1}}, "split into 2 teams"),
        ({"formation": "line"}, "not its nominal one"),
    ],
)
def test_no_re_plan_from_a_split_or_another_formation(change: dict, expected: str) -> None:
    program = _program(_mission())
    hold = dataclasses.replace(hold_epoch(program, 22_580_000, "hold: seen"), **change)
    reason = replan(program, hold, Hold.resume_step(program.mission, hold.switch_t_us))
    assert isinstance(reason, str) and expected in reason


def test_no_re_plan_when_nothing_unmapped_is_in_range_of_the_hold() -> None:
    program = _program(_mission())
    hold = hold_epoch(program, 6_000_000, "hold: seen")  # on the ground, 12 m from the pole
    reason = replan(program, hold, Hold.resume_step(program.mission, hold.switch_t_us))
    assert reason == "no unmapped obstacle is within detection range of where the swarm holds"
