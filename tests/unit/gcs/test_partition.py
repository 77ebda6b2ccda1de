"""A partition's side holds and the sides rejoin (gcs.flight.partition): the numbers, the announcer,
the rejoin epoch, what counts as heard again, and the flight on from the hold."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.core.braking import BrakingReference
from gcs.flight.partition import (
    REJOIN_SETTLE_S,
    HealWatch,
    announcer,
    burst_start,
    is_partition_epoch,
    is_rejoin_epoch,
    partition_cause,
    partition_hold,
    rejoin_epoch,
    rejoin_hold,
    rejoin_number,
    rejoin_resume_step,
    resumed,
)
from gcs.flight.plan import reference_profile
from gcs.flight.program import FlightProgram
from gcs.flight.switching import mission_plan
from protocols.codec import FormationEpoch, StateFlags
from protocols.mission import load_mission

ROOT = Path(__file__).resolve().parents[3]
START_US = 5_000_000
HOLD_US = 20_000_000
LOSS_US = 400_000
FLYING = int(StateFlags.ARMED | StateFlags.OFFBOARD)
HOLDING = FLYING | int(StateFlags.HOLDING)


@pytest.fixture(scope="module")
def s1() -> FlightProgram:
    mission = load_mission(ROOT / "missions/paper-s1-diamond.yaml")
    return FlightProgram.build(mission, mission_plan(mission), START_US)


def _side(s1: FlightProgram, lost: frozenset[int]) -> tuple[FlightProgram, FormationEpoch]:
    """The program of the side that lost ``lost`` in one partition epoch switching at HOLD_US."""
    loss = s1.loss_epoch(HOLD_US - 5 * 20_000, dict.fromkeys(lost, "silent"))
    cause = partition_cause(loss.cause, 4 - len(lost), 4, s1.mission.safety.partition_hold_s)
    after = s1.after_loss(loss.epoch, loss.switch_t_us, lost, cause)
    return after, after.epoch(loss.epoch)


def test_a_rejoin_is_numbered_beyond_what_either_side_can_have_numbered(s1: FlightProgram) -> None:
    # Each vehicle lost can cost a side one loss epoch, and the partition epoch one more.
    assert rejoin_number(s1) == s1.next_free_epoch + 4
    after, epoch = _side(s1, frozenset({3, 4}))
    assert is_partition_epoch(epoch) and not is_rejoin_epoch(epoch)
    assert rejoin_number(s1) > after.next_free_epoch
    assert burst_start(after) == epoch.epoch


def test_the_lowest_system_id_of_the_swarm_before_announces(s1: FlightProgram) -> None:
    assert announcer(s1, HOLD_US) == 1
    after, _ = _side(s1, frozenset({1}))  # a later partition of the survivors: 2 is lowest
    assert announcer(after, HOLD_US + 1_000_000) == 2


def test_the_side_without_the_leader_holds_on_its_successor(s1: FlightProgram) -> None:
    after, epoch = _side(s1, frozenset({1, 2}))
    assert epoch.leader_of_team == {0: 3}
    lead = partition_hold(after, epoch, 3, np.zeros(3))
    follower = partition_hold(after, epoch, 4, np.zeros(3))
    assert lead.braking is not None and follower.braking is None
    hold_s = s1.mission.safety.partition_hold_s
    assert lead.resume_t_us == epoch.switch_t_us + round(hold_s * 1e6)
    assert lead.replanned is None and "not heard holding again" in lead.reason
    # The successor brakes from where its own slot was: no jump at the hold.
    reference = after.reference_of(3, True, epoch.switch_t_us)
    assert reference is not None
    start = lead.reference_at(epoch.switch_t_us)
    assert start is not None
    assert np.allclose(start.pos_enu_m, reference.pos_enu_m, atol=1e-9)


def test_the_rejoin_holds_the_whole_formation_where_the_announcers_side_braked(s1: FlightProgram) -> None:
    switch = HOLD_US + 3_000_000
    rejoin = rejoin_epoch(s1, HOLD_US, switch, "vehicles 3, 4 heard holding again")
    assert is_rejoin_epoch(rejoin) and rejoin.epoch == rejoin_number(s1)
    assert sorted(rejoin.team_of) == [1, 2, 3, 4] and rejoin.leader_of_team == {0: 1}
    assert rejoin.switch_t_us == switch
    reference = s1.reference_of(1, True, HOLD_US)
    assert reference is not None
    max_acc = reference_profile(s1.mission).max_acc_mps2
    rest = BrakingReference.from_sample(reference, HOLD_US / 1e6, max_acc).rest_pos_enu_m
    assert np.allclose(rejoin.team_waypoints_enu_m[0][0], rest)
    # The leader holds still there; the announcer's own hold is the one that reports.
    lead, other = rejoin_hold(s1, rejoin, 1, np.zeros(3)), rejoin_hold(s1, rejoin, 3, np.zeros(3))
    sample = lead.reference_at(switch + 500_000)
    assert sample is not None and np.allclose(sample.pos_enu_m, rest) and not np.any(sample.vel_enu_mps)
    assert lead.detected and not other.detected
    assert lead.resume_t_us == rejoin_resume_step(s1, rejoin) == switch + round(REJOIN_SETTLE_S * 1e6)


def test_the_rejoined_swarm_flies_on_from_the_hold_to_the_goal(s1: FlightProgram) -> None:
    rejoin = rejoin_epoch(s1, HOLD_US, HOLD_US + 3_000_000, "healed")
    program = resumed(s1, rejoin)
    assert isinstance(program, FlightProgram), program
    resume = rejoin_resume_step(s1, rejoin)
    assert program.first_epoch == rejoin.epoch + 1 and program.flight.start_t_us == resume
    first = program.epoch(program.first_epoch)
    assert first.cause.startswith("flown on after the rejoin")
    start = program.reference_of(1, True, resume)
    assert start is not None
    assert np.allclose(start.pos_enu_m, rejoin.team_waypoints_enu_m[0][0], atol=1e-6)
    end = program.reference_of(1, True, program.flight.land_t_us)
    assert end is not None
    assert np.allclose(end.pos_enu_m[:2], s1.mission.reference.points_m()[-1][:2], atol=1e-6)


def test_a_turning_waypoint_mission_flies_on_through_the_waypoints_not_yet_reached() -> None:
    """The V of five turns with its path (north, then east at (0, 15)): held on the second leg it
    flies on to the goal only, facing where it held (no turn of the formation at the resume)."""
    mission = load_mission(ROOT / "tests/scenarios/missions/v-north-then-east.yaml")
    program = FlightProgram.build(mission, mission_plan(mission), START_US)
    for hold_us, ahead in (
        (HOLD_US, [(0.0, 15.0, 5.0), (15.0, 15.0, 5.0)]),
        (30_000_000, [(15.0, 15.0, 5.0)]),
    ):
        rejoin = rejoin_epoch(program, hold_us, hold_us + 3_000_000, "healed")
        after = resumed(program, rejoin)
        assert isinstance(after, FlightProgram), after
        assert after.mission.reference.points_m() == ahead
        held = program.formation_heading_at(hold_us)
        assert held is not None
        assert after.formation_heading_at(after.flight.start_t_us) == pytest.approx(held, abs=1e-9)
        hold = rejoin_hold(program, rejoin, 1, np.zeros(3))
        assert hold.heading_rad == pytest.approx(held, abs=1e-9)


def test_a_swarm_split_in_teams_rejoins_but_lands_saying_why() -> None:
    mission = load_mission(ROOT / "tests/scenarios/missions/ring-grid-turn.yaml")
    program = FlightProgram.build(mission, mission_plan(mission), START_US)
    hold_us = 30_000_000
    rejoin = rejoin_epoch(program, hold_us, hold_us + 3_000_000, "healed")
    assert len(rejoin.leader_of_team) == 2
    why = resumed(program, rejoin)
    assert isinstance(why, str) and "teams" in why
    hold = rejoin_hold(program, rejoin, min(rejoin.team_of), np.zeros(3))
    assert hold.replanned is None and f"not flown on from the hold: {why}" in hold.reason


def _watch() -> HealWatch:
    return HealWatch(frozenset({2, 3, 4}), frozenset({3, 4}), HOLD_US, LOSS_US)


def test_healed_once_every_vehicle_has_been_heard_holding_for_the_loss_time() -> None:
    watch = _watch()
    t = HOLD_US + 2_000_000
    for step in range(0, LOSS_US + 20_000, 20_000):
        watch.hear(t + step, {s: (t + step - 10_000, HOLDING) for s in (2, 3, 4)})
        assert watch.healed(t + step) == (step >= LOSS_US)
        assert not watch.flew_on(t + step)


def test_a_missing_stale_or_old_state_restarts_the_wait_for_the_heal() -> None:
    t = HOLD_US + 2_000_000
    for heard in (
        {2: (t, HOLDING), 3: (t, HOLDING)},  # vehicle 4 not heard
        {2: (t, HOLDING), 3: (t, HOLDING), 4: (t - LOSS_US - 1, HOLDING)},  # 4's newest too old
        {2: (t, HOLDING), 3: (t, HOLDING), 4: (HOLD_US - 1, HOLDING)},  # from before the hold
        {2: (t, HOLDING), 3: (t, HOLDING), 4: (t, FLYING)},  # 4 not holding
    ):
        watch = _watch()
        watch.hear(t, {s: (t, HOLDING) for s in (2, 3, 4)})
        watch.hear(t + LOSS_US - 20_000, heard)
        watch.hear(t + LOSS_US, {s: (t + LOSS_US, HOLDING) for s in (2, 3, 4)})
        assert not watch.healed(t + LOSS_US), heard


def test_a_lost_vehicle_heard_flying_for_the_loss_time_means_the_others_flew_on() -> None:
    watch = _watch()
    t = HOLD_US + 2_000_000
    watch.hear(t, {3: (t, FLYING)})
    assert not watch.flew_on(t)
    watch.hear(t + LOSS_US, {3: (t + LOSS_US, FLYING)})
    assert watch.flew_on(t + LOSS_US) and not watch.healed(t + LOSS_US)
    # A side member flying (not one the partition took) says nothing of the other side.
    other = _watch()
    other.hear(t, {2: (t, FLYING)})
    other.hear(t + LOSS_US, {2: (t + LOSS_US, FLYING)})
    assert not other.flew_on(t + LOSS_US)
