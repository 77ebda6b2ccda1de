"""What the swarm flies from a start step: one program, the same in every agent and the supervisor.

A program is the swarm leader's flight plan (:mod:`gcs.flight.plan`) and, for a mission with
obstacles, the phase schedule of its obstacle plan (:mod:`gcs.flight.switching`), with its formation
epochs numbered from ``first_epoch``. The flight begins with the program of the mission file
(epochs from 0); a re-plan in flight (:mod:`gcs.flight.replan`) starts another one whose epochs follow
the hold's, so that epoch numbers keep increasing over the whole run as the channel requires.
A loss (:mod:`gcs.flight.loss`) goes on with the same program repaired: :meth:`FlightProgram.after_loss`
numbers the loss epoch ``next_free_epoch`` and the phases after it on from there, and every epoch,
offset and leader reference it gives from then on leaves the lost vehicles out.
Pure: every agent derives the same program from the same inputs.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gcs.core.path_heading import PathHeading, rotated_offsets
from gcs.core.plan import Plan
from gcs.core.reference import ReferenceSample
from gcs.flight.loss import BURST_US, Loss, Triple, glide_step, glide_us, loss_cause, repair_epoch, shifted
from gcs.flight.plan import FlightPlan, flight_plan
from gcs.flight.switching import MovingOffsets, PhaseSchedule
from protocols.codec import FormationEpoch
from protocols.mission import Mission


def start_epoch(mission: Mission, switch_t_us: int, number: int = 0) -> FormationEpoch:
    """The first epoch of a mission without obstacles: its default formation, one team led by the
    first leader, the mission's graph (both directions)."""
    leader = mission.leader_ids()[0]
    offsets = mission.formation_offsets()
    edges = tuple(sorted({pair for a, b in mission.edges() for pair in ((a, b), (b, a))}))
    return FormationEpoch(
        epoch=number,
        formation=mission.default_formation,
        switch_t_us=switch_t_us,
        team_of=dict.fromkeys(mission.system_ids(), 0),
        leader_of_team={0: leader},
        offsets_enu_m={sysid: tuple(float(c) for c in offset) for sysid, offset in offsets.items()},
        edges=edges,
        team_waypoints_enu_m={0: tuple(tuple(float(c) for c in p) for p in mission.reference.points_m())},
        cause="start",
    )


@dataclass(frozen=True, eq=False)
class FlightProgram:
    """A flight from its start step (module docstring); build with :meth:`build`.

    Attributes:
        mission: the mission it flies (the file's, or the re-planned one).
        flight: the swarm leader's reference and landing schedule.
        schedule: the obstacle plan's phases, or None without obstacles.
        first_epoch: the number of its first epoch.
        start_cause: the cause its first epoch gives (a re-plan says so), or None for the plan's.
        losses: the vehicles lost so far, in order (:meth:`after_loss`); the last one's epoch is
            the loss epoch, and every epoch the program gives leaves every lost vehicle out.
    """

    mission: Mission
    flight: FlightPlan
    schedule: PhaseSchedule | None
    first_epoch: int
    start_cause: str | None = None
    losses: tuple[Loss, ...] = ()

    @functools.cached_property
    def _path_heading(self) -> PathHeading | None:
        """The formation frame's heading along the path, when it turns with it and no obstacle plan
        does so already (the planner's slots come in the path's frame)."""
        if not self.mission.rotate_with_heading or self.schedule is not None:
            return None
        leader = self.mission.vehicle(self.mission.leader_ids()[0])
        offsets = self.mission.formation_offsets()
        radius_m = max((math.hypot(o[0], o[1]) for o in offsets.values()), default=0.0)
        speed_mps = self.mission.reference.cruise_speed_mps
        return PathHeading(
            self.flight.cruise.sample,
            self.flight.start_t_us / 1e6,
            self.flight.land_t_us / 1e6,
            math.radians(leader.initial_yaw_deg),
            max_rate_rad_s=speed_mps / radius_m if radius_m > 0 else math.inf,
        )

    def formation_heading_at(self, t_us: int) -> float | None:
        """The heading (rad, paper convention) the formation frame and the vehicles' yaw follow at
        ``t_us`` under ``rotate_with_heading`` without an obstacle plan (:mod:`gcs.core.path_heading`);
        None when the offsets are flown as the program gives them."""
        heading = self._path_heading
        return None if heading is None else heading.at(t_us / 1e6)

    @classmethod
    def build(
        cls,
        mission: Mission,
        plan: Plan | None,
        start_t_us: int,
        first_epoch: int = 0,
        start_cause: str | None = None,
    ) -> FlightProgram:
        """The program of ``mission`` (obstacle plan ``plan``, None without obstacles) from ``start_t_us``.

        Raises:
            UserError: a phase's neighbour graph leaves a vehicle without a path to a leader.
        """
        if plan is None:
            return cls(mission, flight_plan(mission, start_t_us), None, first_epoch, start_cause)
        schedule = PhaseSchedule.build(mission, plan, start_t_us)
        return cls(mission, schedule.flight, schedule, first_epoch, start_cause)

    @property
    def epoch_count(self) -> int:
        """How many epochs the program has."""
        return 1 if self.schedule is None else len(self.schedule.switch_t_us)

    @property
    def next_free_epoch(self) -> int:
        """The number of the first epoch after the program's (a hold's)."""
        return self.first_epoch + self.epoch_count

    @property
    def swarm_leader(self) -> int:
        """The vehicle whose reference is the flight plan's (the plan's leader, else the first)."""
        return self.schedule.plan.leader if self.schedule is not None else self.mission.leader_ids()[0]

    def pinned(self, epoch: FormationEpoch) -> frozenset[int]:
        """The vehicles of ``epoch`` that fly a reference of their own (the leader form of Eq. 8):
        its team leaders, and the mission's other leaders flying in it. A second ``role: leader`` of
        the mission file is a *co-leader*: pinned to its own slot, the swarm reference plus its slot
        (or its planned position under an obstacle plan), as the swarm leader is to the reference,
        and a source of the graph's hops (docs/DESIGN.md, "Several leaders")."""
        return frozenset(epoch.leader_of_team.values()) | (self._file_leaders & frozenset(epoch.team_of))

    @functools.cached_property
    def _file_leaders(self) -> frozenset[int]:
        """Every ``role: leader`` of the mission file (asked at every step of every agent)."""
        return frozenset(self.mission.leader_ids())

    def pinned_reference(self, epoch: FormationEpoch, sysid: int, t_us: int) -> ReferenceSample | None:
        """The reference vehicle ``sysid`` is pinned to at step ``t_us`` in ``epoch``, or None for a
        follower: a team leader's own (:meth:`reference_of`); a co-leader's, its team leader's with
        the rates of its slot, since the consensus adds the slot's position itself (the leader form
        of Eq. 8 pins a vehicle to ``r + dᵢ₀``) but not its motion (a slot turning with the path)."""
        team = epoch.team_of[sysid]
        leader = epoch.leader_of_team.get(team)
        if leader is None or sysid not in self.pinned(epoch):
            return None
        lead = self.reference_of(leader, True, t_us)
        if sysid == leader or lead is None:
            return lead
        moving = self.offsets_at(epoch.epoch, t_us)
        if moving is None:
            return lead
        rate = np.subtract(moving.rates_mps[sysid], moving.rates_mps[leader])
        curvature = np.subtract(moving.curvatures_mps2[sysid], moving.curvatures_mps2[leader])
        return shifted(lead, (np.zeros(3), rate, curvature))

    @property
    def lost(self) -> frozenset[int]:
        """Every vehicle lost so far."""
        return frozenset().union(*(loss.lost for loss in self.losses))

    def flying_after(self, t_us: int, lost: frozenset[int]) -> tuple[int, int]:
        """The majority rule of a loss at ``t_us`` (:mod:`gcs.flight.loss`): how many vehicles would
        fly on, and how many flew before the burst of losses it belongs to (those of the last
        :data:`gcs.flight.loss.BURST_US` before it, itself included)."""
        burst = [loss for loss in self.losses if t_us - loss.t_us <= BURST_US]
        before = frozenset().union(*(loss.lost for loss in self.losses if loss not in burst))
        gone = frozenset(lost).union(*(loss.lost for loss in burst))
        vehicles = frozenset(self.mission.system_ids())
        return len(vehicles - before - gone), len(vehicles - before)

    def _base_epoch(self, number: int) -> FormationEpoch:
        """Epoch ``number`` as the plan has it, before any loss."""
        if self.schedule is None:
            epoch = start_epoch(self.mission, self.flight.start_t_us, self.first_epoch)
        else:
            epoch = dataclasses.replace(self.schedule.epoch(number - self.first_epoch), epoch=number)
        if number == self.first_epoch and self.start_cause is not None:
            epoch = dataclasses.replace(epoch, cause=self.start_cause)
        return epoch

    @functools.cached_property
    def _repaired(self) -> dict[int, FormationEpoch]:
        return {}

    def epoch(self, number: int) -> FormationEpoch:
        """Epoch ``number`` of the program (``first_epoch`` ≤ number < ``next_free_epoch``), repaired
        for every loss (:mod:`gcs.flight.loss`); the last loss's number is its loss epoch."""
        if not self.losses:
            return self._base_epoch(number)
        epoch = self._repaired.get(number)
        if epoch is None:
            epoch = self._base_epoch(number)
            for loss in self.losses:
                epoch = repair_epoch(epoch, loss.lost)
            last = self.losses[-1]
            if number == last.number:
                epoch = dataclasses.replace(epoch, switch_t_us=last.t_us, cause=last.cause)
            self._repaired[number] = epoch
        return epoch

    def loss_epoch(self, noticed_t_us: int, lost: Mapping[int, str]) -> FormationEpoch:
        """The loss epoch to announce at step ``noticed_t_us`` for ``lost`` (sysid: why): the next
        free number, switching ``(N + 1)`` control steps later, as a hold epoch does
        (:mod:`gcs.flight.replan`): time for the announcement to reach every agent first."""
        mission = self.mission
        switch = noticed_t_us + (len(mission.vehicles) + 1) * mission.timing.control_period_us
        number = self.next_free_epoch
        return self.after_loss(number, switch, frozenset(lost), loss_cause(dict(lost), noticed_t_us)).epoch(
            number
        )

    def after_loss(self, number: int, t_us: int, lost: frozenset[int], cause: str) -> FlightProgram:
        """The program flown once ``lost`` are gone, from their loss epoch ``number`` switching at
        ``t_us`` (:mod:`gcs.flight.loss`): the phase in force then is epoch ``number``, repaired,
        the phases after it follow, and when the swarm leader's team lost its leader the formation
        glides onto the swarm reference from there.

        Raises:
            ValueError: ``number`` is not the program's next free epoch.
        """
        if number != self.next_free_epoch:
            raise ValueError(f"a loss epoch is numbered {self.next_free_epoch}, not {number}")
        in_force = self.number_at(t_us)
        current = self.epoch(in_force)
        lost_now = frozenset(lost) & frozenset(current.team_of)
        swarm_team = self._base_epoch(in_force).team_of.get(self.swarm_leader)
        repaired = repair_epoch(current, lost_now)
        successor, glide = None, 0
        if current.leader_of_team.get(swarm_team) in lost_now and swarm_team in repaired.leader_of_team:
            successor = repaired.leader_of_team[swarm_team]
            shift, slot = self._shift(t_us), self._slot(successor, t_us)
            glide = glide_us(float(np.linalg.norm(shift[0] + slot[0])), self.mission.timing.control_period_us)
        loss = Loss(number, t_us, lost_now, successor, glide, cause)
        return dataclasses.replace(
            self,
            first_epoch=number - (in_force - self.first_epoch),
            start_cause=None,
            losses=(*self.losses, loss),
        )

    def epochs(self) -> list[FormationEpoch]:
        """Every epoch of the program, in order."""
        return [self.epoch(n) for n in range(self.first_epoch, self.next_free_epoch)]

    def switch_t_us(self, number: int) -> int | None:
        """The switch step of epoch ``number``, or None when the program has no such epoch."""
        index = number - self.first_epoch
        if not 0 <= index < self.epoch_count:
            return None
        if self.losses and number == self.losses[-1].number:
            return self.losses[-1].t_us
        return self.flight.start_t_us if self.schedule is None else self.schedule.switch_t_us[index]

    def offsets_at(self, number: int, t_us: int) -> MovingOffsets | None:
        """The moving offsets of epoch ``number`` at ``t_us`` (None: the epoch's fixed offsets).

        With an obstacle plan, its phase's; under ``rotate_with_heading`` without one, the
        formation-frame offsets turned with the path (:mod:`gcs.core.path_heading`). After a loss,
        from each team's leader in the repaired epoch, lost vehicles left out.
        """
        base = self._base_offsets_at(number, t_us)
        if base is None or not self.losses:
            return base
        epoch, plan = self.epoch(number), self._base_epoch(number)

        def moved(values: dict[int, tuple[float, float, float]]) -> dict[int, tuple[float, float, float]]:
            out = {}
            for sysid, team in epoch.team_of.items():
                leader = epoch.leader_of_team[team]
                own = values[sysid]
                if leader != plan.leader_of_team[team]:
                    own = tuple(float(a - b) for a, b in zip(own, values[leader], strict=True))
                out[sysid] = own
            return out

        return MovingOffsets(moved(base.offsets_m), moved(base.rates_mps), moved(base.curvatures_mps2))

    def _base_offsets_at(self, number: int, t_us: int) -> MovingOffsets | None:
        """The moving offsets of epoch ``number`` at ``t_us`` as the plan has them, before any loss."""
        if self.schedule is not None:
            return self.schedule.offsets_at(number - self.first_epoch, t_us)
        heading = self._path_heading
        if heading is None:
            return None
        t_s = t_us / 1e6
        return MovingOffsets(
            *rotated_offsets(self._base_epoch(number).offsets_enu_m, heading.at(t_s), *heading.rate_at(t_s))
        )

    def settled_t_us(self, number: int) -> int | None:
        """When epoch ``number``'s transition is over (an obstacle plan's); None without a plan."""
        return None if self.schedule is None else self.schedule.settled_t_us(number - self.first_epoch)

    def offsets_track(self, number: int, sample_us: int = 200_000) -> dict | None:
        """The slots of epoch ``number`` as they move once formed, for ``epochs.jsonl`` (or None)."""
        if self.schedule is not None:
            track = self.schedule.offsets_track(number - self.first_epoch)
            return track if track is None or not self.losses else self._repaired_track(number, track)
        if self._path_heading is None:
            return None
        times = range(self.flight.start_t_us, self.flight.land_t_us + 1, sample_us)
        samples = [self.offsets_at(number, t_us) for t_us in times]
        return {
            "t_s": [t_us / 1e6 for t_us in times],
            "offsets_enu_m": {
                str(k): [list(s.offsets_m[k]) for s in samples if s is not None]
                for k in sorted(self.epoch(number).team_of)
            },
        }

    def _repaired_track(self, number: int, track: dict) -> dict:
        """A plan's ``offsets_track`` of epoch ``number`` from the repaired epoch's leaders."""
        epoch, plan = self.epoch(number), self._base_epoch(number)
        slots = {int(k): np.asarray(v, dtype=float) for k, v in track["offsets_enu_m"].items()}
        out = {}
        for sysid, team in sorted(epoch.team_of.items()):
            leader = epoch.leader_of_team[team]
            own = slots[sysid] if leader == plan.leader_of_team[team] else slots[sysid] - slots[leader]
            out[str(sysid)] = own.tolist()
        return {"t_s": track["t_s"], "offsets_enu_m": out}

    def number_at(self, t_us: int) -> int:
        """The number of the program's epoch in force at step ``t_us`` (its first before the start)."""
        number = self.first_epoch
        for candidate in range(self.first_epoch + 1, self.next_free_epoch):
            switch = self.switch_t_us(candidate)
            if switch is not None and switch <= t_us:
                number = candidate
        return number

    def reference_of(self, sysid: int, is_leader: bool, t_us: int) -> ReferenceSample | None:
        """Vehicle ``sysid``'s reference at step ``t_us`` when it leads a team (None for a follower).

        The swarm leader flies the flight plan; the leader of another team tracks that team's
        planned path (``PhaseSchedule.team_reference_at``). After a loss a new leader's reference
        continues from its own slot, the formation gliding onto the swarm reference when the swarm
        leader was lost (:mod:`gcs.flight.loss`). A co-leader's is :meth:`pinned_reference`.
        """
        if not is_leader:
            return None
        if not self.losses:
            if self.schedule is not None and sysid != self.schedule.plan.leader:
                return self.schedule.team_reference_at(sysid, t_us)
            return self.flight.reference_at(t_us)
        shift = self._shift(t_us)
        if sysid == self.swarm_leader:
            return shifted(self.flight.reference_at(t_us), shift)
        if self.schedule is not None and not self._leads_swarm_team(sysid, t_us):
            return shifted(self.schedule.team_reference_at(sysid, t_us), shift)
        return shifted(self.flight.reference_at(t_us), self._slot(sysid, t_us), shift)

    def _leads_swarm_team(self, sysid: int, t_us: int) -> bool:
        """Whether ``sysid`` leads, at ``t_us``, the team the plan gives the swarm leader."""
        number = self.number_at(t_us)
        team = self._base_epoch(number).team_of.get(self.swarm_leader)
        return self.epoch(number).leader_of_team.get(team) == sysid

    def _slot(self, sysid: int, t_us: int) -> Triple:
        """Where the plan puts ``sysid`` from the swarm leader at ``t_us``, with its rates (ENU)."""
        if self.schedule is not None:
            own = self.schedule.team_reference_at(sysid, t_us)
            lead = self.schedule.team_reference_at(self.swarm_leader, t_us)
            return (
                own.pos_enu_m - lead.pos_enu_m,
                own.vel_enu_mps - lead.vel_enu_mps,
                own.acc_enu_mps2 - lead.acc_enu_mps2,
            )
        number = self.number_at(t_us)
        moving = self._base_offsets_at(number, t_us)
        if moving is None:
            offset = np.asarray(self._base_epoch(number).offsets_enu_m[sysid], dtype=float)
            return offset, np.zeros(3), np.zeros(3)
        return tuple(
            np.asarray(values[sysid], dtype=float)
            for values in (moving.offsets_m, moving.rates_mps, moving.curvatures_mps2)
        )  # type: ignore[return-value]

    def _shift(self, t_us: int) -> Triple:
        """The formation's shift at ``t_us`` from the glides of every swarm leader's successor."""
        shift: Triple = (np.zeros(3), np.zeros(3), np.zeros(3))
        for loss in self.losses:
            if loss.successor is not None:
                shift = glide_step(shift, self._slot(loss.successor, t_us), t_us, loss)
        return shift
