"""A swarm cut in parts by its network: each part without a majority holds, and the parts rejoin
when the network heals. Pure, so that every agent and the supervisor agree from the epochs alone.

A partition looks, from each side, like the loss of the other (:mod:`gcs.flight.loss`). A side that
keeps more than half of the vehicles flying before the burst of losses flies on, repaired, as after
any loss. A side without that majority used to land at once. Now it *holds* for
``safety.partition_hold_s``: its loss epoch is announced as a *partition epoch* (the same repaired
epoch, its cause starting with :data:`PARTITION_CAUSE`), and every vehicle of the side holds from
its switch step as after an unmapped obstacle (:class:`gcs.flight.hold.Hold`): the team leaders of
the repaired epoch (a successor where the side lost its leader) brake their references to rest and
the rest keep their slots around them. Then one of three things happens:

- **The network heals and every vehicle is holding.** No side was a majority (an even split, or
  three parts), so nobody flew on. The *announcer*, the lowest system id of the epoch in force
  before the partition (every agent knows it), waits until it has heard a fresh, holding state of
  every vehicle of that epoch for ``safety.vehicle_loss_s``, then announces a *rejoin epoch*
  (:func:`rejoin_epoch`): the whole formation of before the partition, held at the rest points the
  announcer's side braked to, numbered :func:`rejoin_number` and switching ``N + 1`` control steps
  later. Every agent of both sides takes it at its switch step: the program of before the
  partition, the lost vehicles readmitted, a hold of :data:`REJOIN_SETTLE_S` in which the two
  sides' slots close up (they braked from steps a few control periods apart), then the flight goes
  on from where the swarm holds (:func:`gcs.flight.replan.replan`, with the cause of the rejoin), or,
  where a mission cannot be flown on from a hold (a split into teams, waypoints, an earlier loss),
  the whole swarm descends in formation and lands, saying why.
- **The network heals and the others flew on.** A vehicle of the other side is heard flying, not
  holding, for ``safety.vehicle_loss_s``: that side was the majority and has repaired the swarm
  without this one. It lands where it is (there is no formation to rejoin: its slot is gone).
- **Nothing is heard.** At the end of the hold the side descends in formation and lands, as before.

Why a single announcer: the two sides braked from different steps, so their rest points differ
by centimetres; the rejoin epoch fixes one of them (and one switch step, one resume step) for
everyone. Why the rejoin epoch's number is :func:`rejoin_number` and not the next free one: the
two sides have numbered their own epochs during the partition (a sparse side may have announced
a loss epoch before its partition epoch), so only a number beyond any of theirs is free on both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.core.reference import ReferenceSample
from gcs.flight.hold import Hold
from gcs.flight.loss import BURST_US
from gcs.flight.program import FlightProgram
from gcs.flight.replan import held_epoch, held_heading, replan
from protocols.codec import FormationEpoch, StateFlags

PARTITION_CAUSE = "partition"
"""How every partition epoch's ``cause`` begins."""
REJOIN_CAUSE = "rejoin"
"""How every rejoin epoch's ``cause`` begins."""
REJOIN_SETTLE_S = 2.0
"""How long the rejoined swarm holds before it flies on, seconds: the two sides' slots close the
centimetres between their rest points (the formation's convergence time is under 2 s)."""

_OFFBOARD_BIT, _HOLDING_BIT = int(StateFlags.OFFBOARD), int(StateFlags.HOLDING)


def is_partition_epoch(epoch: FormationEpoch | None) -> bool:
    """True for a partition epoch (module docstring)."""
    return epoch is not None and epoch.cause.startswith(PARTITION_CAUSE)


def is_rejoin_epoch(epoch: FormationEpoch | None) -> bool:
    """True for a rejoin epoch (module docstring)."""
    return epoch is not None and epoch.cause.startswith(REJOIN_CAUSE)


def partition_cause(loss_cause: str, left: int, before: int, hold_s: float) -> str:
    """The cause of a partition epoch: the loss epoch's, and why the side holds rather than flies on."""
    return (
        f"{PARTITION_CAUSE}: {left} of the {before} vehicles flying are left, no majority, as a network "
        f"partition would look from either side; holding for up to {hold_s:g} s for the rest "
        f"({loss_cause})"
    )


def rejoin_number(before: FlightProgram) -> int:
    """The rejoin epoch's number after a partition of the swarm flying ``before`` (module docstring):
    beyond every number either side can have given, one loss epoch per lost vehicle and a partition
    epoch, during the partition."""
    return before.next_free_epoch + len(before.mission.vehicles)


def announcer(before: FlightProgram, t_us: int) -> int:
    """The vehicle that announces the rejoin: the lowest system id flying at ``t_us`` before the
    partition."""
    return min(before.epoch(before.number_at(t_us)).team_of)


def rejoin_epoch(before: FlightProgram, hold_t_us: int, switch_t_us: int, healed: str) -> FormationEpoch:
    """The rejoin epoch (module docstring): the formation ``before`` flew at ``hold_t_us`` (the step the
    announcer's side began to hold), held at the rest points its team leaders' references braked to
    from there, switching at ``switch_t_us``; ``healed`` says what was heard again."""
    cause = f"{REJOIN_CAUSE}: the partition healed ({healed}); the swarm holds together, then flies on"
    return held_epoch(before, rejoin_number(before), hold_t_us, switch_t_us, cause)


def burst_start(after: FlightProgram) -> int:
    """The number of the first loss epoch of the burst ``after``'s last loss belongs to: the program
    flown before it is the one a rejoin goes back to (a sparse side may have announced a partition's
    first vehicles in a loss epoch of their own)."""
    last = after.losses[-1]
    return next(loss.number for loss in after.losses if last.t_us - loss.t_us <= BURST_US)


def partition_hold(after: FlightProgram, epoch: FormationEpoch, sysid: int, pos_enu_m: np.ndarray) -> Hold:
    """Vehicle ``sysid``'s hold from partition epoch ``epoch`` of program ``after`` (module docstring):
    from the epoch's switch step, for ``safety.partition_hold_s``, its offsets fixed there; a team
    leader of the repaired epoch brakes its reference from there."""
    mission, t_us = after.mission, epoch.switch_t_us
    hold_s = mission.safety.partition_hold_s
    is_leader = epoch.leader_of_team.get(epoch.team_of[sysid]) == sysid
    moving = after.offsets_at(epoch.epoch, t_us)
    return Hold.begin(
        mission,
        t_us,
        pos_enu_m=pos_enu_m,
        offsets_m=epoch.offsets_enu_m if moving is None else moving.offsets_m,
        reference=after.reference_of(sysid, is_leader, t_us),
        replanned=f"the rest of the swarm was not heard holding again within {hold_s:g} s",
        cause=epoch.cause,
        detected=True,
        hold_s=hold_s,
        heading_rad=after.formation_heading_at(t_us),
    )


def rejoin_resume_step(before: FlightProgram, rejoin: FormationEpoch) -> int:
    """The step the rejoined swarm flies on from: :data:`REJOIN_SETTLE_S` after the rejoin's switch."""
    return Hold.resume_step(before.mission, rejoin.switch_t_us, REJOIN_SETTLE_S)


def resumed(before: FlightProgram, rejoin: FormationEpoch) -> FlightProgram | str:
    """The program the rejoined swarm flies on with, from where it holds, or why there is none."""
    cause = f"flown on after the {REJOIN_CAUSE} at t={rejoin.switch_t_us / 1e6:.2f} s"
    return replan(before, rejoin, rejoin_resume_step(before, rejoin), cause)


def rejoin_hold(before: FlightProgram, rejoin: FormationEpoch, sysid: int, pos_enu_m: np.ndarray) -> Hold:
    """Vehicle ``sysid``'s hold from the rejoin epoch's switch step, for :data:`REJOIN_SETTLE_S`, then
    the resumed program (:func:`resumed`) or the descent. A team leader holds at its rest point; the
    announcer's hold is the one that reports (``detected``)."""
    team = rejoin.team_of[sysid]
    rest = rejoin.team_waypoints_enu_m[team][0]
    is_leader = rejoin.leader_of_team[team] == sysid
    still = ReferenceSample(np.array(rest, dtype=float), np.zeros(3), np.zeros(3)) if is_leader else None
    flown_on = resumed(before, rejoin)
    return Hold.begin(
        before.mission,
        rejoin.switch_t_us,
        pos_enu_m=pos_enu_m,
        offsets_m=rejoin.offsets_enu_m,
        reference=still,
        replanned=flown_on
        if isinstance(flown_on, FlightProgram)
        else f"not flown on from the hold: {flown_on}",
        cause=rejoin.cause,
        detected=sysid == min(rejoin.team_of),
        hold_s=REJOIN_SETTLE_S,
        heading_rad=None
        if before.formation_heading_at(rejoin.switch_t_us) is None
        else held_heading(before.mission, rejoin),
    )


@dataclass
class HealWatch:
    """What a held side hears of the vehicles it lost, step by step (module docstring).

    Attributes:
        expected: every vehicle flying before the partition but this one.
        lost: the vehicles the partition took from this side.
        hold_t_us: the step this side began to hold; states from before it do not count.
        fresh_us: the oldest a state may be to count as heard now (``safety.vehicle_loss_s``).
    """

    expected: frozenset[int]
    lost: frozenset[int]
    hold_t_us: int
    fresh_us: int
    _holding_since: int | None = None
    _flying_since: int | None = None

    def hear(self, t_us: int, latest: dict[int, tuple[int, int]]) -> None:
        """Update from the newest state heard of each vehicle at step ``t_us`` (sysid -> (state's
        time, its flags)); vehicles not heard are left out of ``latest``."""

        fresh = {
            sysid: flags
            for sysid, (state_t_us, flags) in latest.items()
            if state_t_us >= self.hold_t_us and t_us - state_t_us <= self.fresh_us
        }
        holding = all(s in fresh and fresh[s] & _HOLDING_BIT for s in self.expected)
        flying = any(
            s in fresh and fresh[s] & _OFFBOARD_BIT and not fresh[s] & _HOLDING_BIT for s in self.lost
        )
        self._holding_since = _since(self._holding_since, t_us) if holding else None
        self._flying_since = _since(self._flying_since, t_us) if flying else None

    def healed(self, t_us: int) -> bool:
        """Every vehicle has been heard holding for ``fresh_us`` up to step ``t_us``: time to rejoin."""
        return self._holding_since is not None and t_us - self._holding_since >= self.fresh_us

    def flew_on(self, t_us: int) -> bool:
        """A lost vehicle has been heard flying, not holding, for ``fresh_us``: the others flew on."""
        return self._flying_since is not None and t_us - self._flying_since >= self.fresh_us


def _since(since_us: int | None, t_us: int) -> int:
    """When a condition that holds at ``t_us`` began: ``since_us``, or now if it did not hold before."""
    return t_us if since_us is None else since_us
