"""What the swarm flies from a start step: one program, the same in every agent and the supervisor.

A program is the swarm leader's flight plan (:mod:`gcs.flight.plan`) and, for a mission with
obstacles, the phase schedule of its obstacle plan (:mod:`gcs.flight.switching`), with its formation
epochs numbered from ``first_epoch``. The flight begins with the program of the mission file
(epochs from 0); a re-plan in flight (:mod:`gcs.flight.replan`) starts another one whose epochs follow
the hold's, so that epoch numbers keep increasing over the whole run as the channel requires.
Pure: every agent derives the same program from the same inputs.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

from gcs.core.path_heading import PathHeading, rotated_offsets
from gcs.core.plan import Plan
from gcs.core.reference import ReferenceSample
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
    """

    mission: Mission
    flight: FlightPlan
    schedule: PhaseSchedule | None
    first_epoch: int
    start_cause: str | None = None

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

    def epoch(self, number: int) -> FormationEpoch:
        """Epoch ``number`` of the program (``first_epoch`` ≤ number < ``next_free_epoch``)."""
        if self.schedule is None:
            epoch = start_epoch(self.mission, self.flight.start_t_us, self.first_epoch)
        else:
            epoch = dataclasses.replace(self.schedule.epoch(number - self.first_epoch), epoch=number)
        if number == self.first_epoch and self.start_cause is not None:
            epoch = dataclasses.replace(epoch, cause=self.start_cause)
        return epoch

    def epochs(self) -> list[FormationEpoch]:
        """Every epoch of the program, in order."""
        return [self.epoch(n) for n in range(self.first_epoch, self.next_free_epoch)]

    def switch_t_us(self, number: int) -> int | None:
        """The switch step of epoch ``number``, or None when the program has no such epoch."""
        index = number - self.first_epoch
        if not 0 <= index < self.epoch_count:
            return None
        return self.flight.start_t_us if self.schedule is None else self.schedule.switch_t_us[index]

    def offsets_at(self, number: int, t_us: int) -> MovingOffsets | None:
        """The moving offsets of epoch ``number`` at ``t_us`` (None: the epoch's fixed offsets).

        With an obstacle plan, its phase's; under ``rotate_with_heading`` without one, the
        formation-frame offsets turned with the path (:mod:`gcs.core.path_heading`).
        """
        if self.schedule is not None:
            return self.schedule.offsets_at(number - self.first_epoch, t_us)
        heading = self._path_heading
        if heading is None:
            return None
        t_s = t_us / 1e6
        return MovingOffsets(
            *rotated_offsets(self.epoch(number).offsets_enu_m, heading.at(t_s), *heading.rate_at(t_s))
        )

    def offsets_track(self, number: int, sample_us: int = 200_000) -> dict | None:
        """The slots of epoch ``number`` as they move once formed, for ``epochs.jsonl`` (or None)."""
        if self.schedule is not None:
            return self.schedule.offsets_track(number - self.first_epoch)
        if self._path_heading is None:
            return None
        times = range(self.flight.start_t_us, self.flight.land_t_us + 1, sample_us)
        samples = [self.offsets_at(number, t_us) for t_us in times]
        return {
            "t_s": [t_us / 1e6 for t_us in times],
            "offsets_enu_m": {
                str(k): [list(s.offsets_m[k]) for s in samples if s is not None]
                for k in sorted(self.mission.system_ids())
            },
        }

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
        planned path (``PhaseSchedule.team_reference_at``).
        """
        if not is_leader:
            return None
        if self.schedule is not None and sysid != self.schedule.plan.leader:
            return self.schedule.team_reference_at(sysid, t_us)
        return self.flight.reference_at(t_us)
