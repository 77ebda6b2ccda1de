"""The program after a loss (gcs.flight.loss, FlightProgram.after_loss): repaired epochs, offsets from
the new leader, and a successor's reference that continues the lost leader's without a jump."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.flight.loss import BURST_US, GLIDE_PEAK_MPS, is_loss_epoch
from gcs.flight.program import FlightProgram
from gcs.flight.switching import check_epoch_topology, mission_plan
from protocols.mission import Mission, load_mission

ROOT = Path(__file__).resolve().parents[3]
START_US = 5_000_000
PERIOD_US = 20_000


def _program(path: str) -> FlightProgram:
    mission = load_mission(ROOT / path)
    return FlightProgram.build(mission, mission_plan(mission), START_US)


@pytest.fixture(scope="module")
def s1() -> FlightProgram:
    return _program("missions/paper-s1-diamond.yaml")


def _slots_at(program: FlightProgram, t_us: int) -> dict[int, np.ndarray]:
    """Where the program puts every vehicle at ``t_us``: its team leader's reference plus its slot."""
    number = program.number_at(t_us)
    epoch = program.epoch(number)
    moving = program.offsets_at(number, t_us)
    offsets = epoch.offsets_enu_m if moving is None else moving.offsets_m
    out = {}
    for sysid, team in epoch.team_of.items():
        leader = epoch.leader_of_team[team]
        reference = program.reference_of(leader, True, t_us)
        assert reference is not None
        out[sysid] = np.asarray(reference.pos_enu_m) + np.asarray(offsets[sysid])
    return out


def test_the_leader_lost_the_successor_leads_from_its_own_slot_and_glides_onto_the_path(
    s1: FlightProgram,
) -> None:
    switch = 20_500_000
    loss = s1.loss_epoch(switch - 5 * PERIOD_US, {1: "sent no state"})
    assert is_loss_epoch(loss) and loss.epoch == s1.next_free_epoch and loss.switch_t_us == switch
    after = s1.after_loss(loss.epoch, loss.switch_t_us, frozenset({1}), loss.cause)
    epoch = after.epoch(loss.epoch)
    assert epoch == loss and sorted(epoch.team_of) == [2, 3, 4] and epoch.leader_of_team == {0: 2}
    check_epoch_topology(epoch)
    # No slot moves at the switch: every survivor is asked to be where it was asked to be.
    before, now = _slots_at(s1, switch), _slots_at(after, switch)
    for sysid in (2, 3, 4):
        np.testing.assert_allclose(now[sysid], before[sysid], atol=1e-9)
    # The successor's reference: continuous, never running back along the path, ending on it.
    times = range(switch - PERIOD_US, after.flight.land_t_us, PERIOD_US)
    refs = [after.reference_of(2, True, t) for t in times]
    positions = np.array([r.pos_enu_m for r in refs])
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    # Never faster than the path's speed and the glide's peak together: no jump.
    assert steps.max() <= 1.01 * (s1.mission.reference.cruise_speed_mps + GLIDE_PEAK_MPS) * PERIOD_US / 1e6
    assert min(r.vel_enu_mps[1] for r in refs) >= -1e-9  # the path runs north: no reversal
    end = after.flight.reference_at(after.losses[0].t_us + after.losses[0].glide_us)
    np.testing.assert_allclose(
        after.reference_of(2, True, after.losses[0].t_us + after.losses[0].glide_us).pos_enu_m,
        end.pos_enu_m,
        atol=1e-9,
    )
    # Its velocity is the derivative of its position (the feed-forward is consistent).
    mid = switch + after.losses[0].glide_us // 2
    a, b = (after.reference_of(2, True, t) for t in (mid, mid + 1000))
    np.testing.assert_allclose((b.pos_enu_m - a.pos_enu_m) / 1e-3, a.vel_enu_mps, atol=2e-3)


def test_a_follower_lost_changes_nobody_else(s1: FlightProgram) -> None:
    loss = s1.loss_epoch(20_000_000, {3: "left the formation"})
    after = s1.after_loss(loss.epoch, loss.switch_t_us, frozenset({3}), loss.cause)
    epoch = after.epoch(loss.epoch)
    assert epoch.leader_of_team == {0: 1} and 3 not in epoch.offsets_enu_m
    assert all(3 not in edge for edge in epoch.edges)
    for t_us in (loss.switch_t_us, 30_000_000):
        np.testing.assert_array_equal(
            after.reference_of(1, True, t_us).pos_enu_m, s1.reference_of(1, True, t_us).pos_enu_m
        )
    assert after.losses[0].successor is None


def test_losses_chain_and_number_their_epochs_on(s1: FlightProgram) -> None:
    first = s1.loss_epoch(18_000_000, {1: "silent"})
    after = s1.after_loss(first.epoch, first.switch_t_us, frozenset({1}), first.cause)
    second = after.loss_epoch(22_000_000, {2: "silent"})
    assert second.epoch == first.epoch + 1
    again = after.after_loss(second.epoch, second.switch_t_us, frozenset({2}), second.cause)
    assert again.epoch(second.epoch).leader_of_team == {0: 3} and again.lost == {1, 2}
    t = second.switch_t_us
    np.testing.assert_allclose(_slots_at(again, t)[3], _slots_at(after, t)[3], atol=1e-9)
    glide_end = again.losses[-1].t_us + again.losses[-1].glide_us
    np.testing.assert_allclose(
        again.reference_of(3, True, glide_end).pos_enu_m,
        again.flight.reference_at(glide_end).pos_enu_m,
        atol=1e-9,
    )
    with pytest.raises(ValueError, match="numbered"):
        s1.after_loss(first.epoch + 5, first.switch_t_us, frozenset({1}), first.cause)


def test_turning_slots_keep_their_place_when_the_leader_is_lost() -> None:
    program = _program("tests/scenarios/missions/v-north-then-east.yaml")
    mission: Mission = program.mission
    leader = mission.leader_ids()[0]
    switch = (program.flight.start_t_us + program.flight.land_t_us) // 2 // PERIOD_US * PERIOD_US
    loss = program.loss_epoch(switch - 10 * PERIOD_US, {leader: "silent"})
    after = program.after_loss(loss.epoch, loss.switch_t_us, frozenset({leader}), loss.cause)
    before, now = _slots_at(program, loss.switch_t_us), _slots_at(after, loss.switch_t_us)
    for sysid in now:
        np.testing.assert_allclose(now[sysid], before[sysid], atol=1e-6)


def test_a_team_leader_lost_in_a_split_is_succeeded_in_its_team_for_the_rest_of_the_plan() -> None:
    program = _program("missions/paper-s3-case1-split.yaml")
    loss = program.loss_epoch(40_000_000, {2: "silent"})
    after = program.after_loss(loss.epoch, loss.switch_t_us, frozenset({2}), loss.cause)
    epoch = after.epoch(loss.epoch)
    assert epoch.team_of == {1: 0, 4: 0, 3: 1} and epoch.leader_of_team == {0: 1, 1: 3}
    # Vehicle 3 leads its team from its own planned position; the swarm leader flies on unchanged.
    t = loss.switch_t_us
    np.testing.assert_allclose(
        after.reference_of(3, True, t).pos_enu_m, program.schedule.team_reference_at(3, t).pos_enu_m
    )
    np.testing.assert_array_equal(
        after.reference_of(1, True, t).pos_enu_m, program.reference_of(1, True, t).pos_enu_m
    )
    # The later phases (merge, diamond) follow, numbered on, without vehicle 2.
    later = [after.epoch(n) for n in range(loss.epoch + 1, after.next_free_epoch)]
    assert [e.formation for e in later] == ["merged", "diamond"]
    assert all(2 not in e.team_of and e.switch_t_us > t for e in later)
    for e in later:
        check_epoch_topology(e)


def test_the_majority_rule_counts_a_burst_of_losses_as_one(s1: FlightProgram) -> None:
    # One of four lost: three fly on; half at once (a partition looks so): no majority.
    assert s1.flying_after(20_000_000, frozenset({3})) == (3, 4)
    assert s1.flying_after(20_000_000, frozenset({3, 4})) == (2, 4)
    first = s1.loss_epoch(16_000_000, {3: "silent"})
    after = s1.after_loss(first.epoch, first.switch_t_us, frozenset({3}), first.cause)
    # A second loss seconds later is a burst of its own: two of the three flying fly on ...
    assert after.flying_after(first.switch_t_us + 8_000_000, frozenset({1})) == (2, 3)
    # ... but within BURST_US of the first it joins its burst: two of four.
    assert after.flying_after(first.switch_t_us + BURST_US, frozenset({1})) == (2, 4)
