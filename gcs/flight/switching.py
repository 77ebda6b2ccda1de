"""The I/O-free execution of an obstacle plan's phases, shared by the supervisor and every agent.

A mission with obstacles is planned before take-off (:func:`mission_plan`, pure and deterministic,
so every agent recomputes the same plan from the mission file). :class:`PhaseSchedule` then fixes,
from the plan and the start step alone:

- the swarm leader's reference: the climb, then the plan's collision-free path
  (:func:`gcs.flight.plan.flight_plan` with the plan);
- the leader's progress ``s(t)`` along that path, metres: the arc its reference has covered at
  time ``t`` (the reference stops at every corner, so ``s`` lags ``cruise_speed × t``; measuring
  progress on the reference itself keeps every phase where the planner put it along the path);
  after the reference has come to rest at the goal ``s`` grows at cruise speed, as the plan's
  execution model says (:mod:`gcs.core.plan`);
- the switch step of phase ``k`` (epoch ``k``): the first control step at which ``s`` reaches the
  phase's trigger, and no earlier than the end of the climb (a phase triggered at 0 switches as
  the path begins); phase 0 at the start step;
- the offsets every vehicle holds at step ``t`` (ENU metres, from its team leader) and their first
  and second rates: where the plan's execution model (:mod:`gcs.core.plan`, the motion the planner
  checked for clearance and separation) puts each vehicle relative to its team leader at progress
  ``s(t)``. So the offsets follow the leader's path for "path" and "trail" teams, and a switch moves
  every vehicle from where the previous phase put it to where the new one puts it, all with the
  same progress, instead of a jump that would cut across an obstacle. The progress is the
  model's own (:func:`gcs.core.plan.transition_progress`, eased so that a vehicle can track it
  without lag), clocked by the leader's travel ``s(t)`` since the trigger: at cruise speed a change
  takes the planner's transition time (the paper's 5 s), and where the leader slows at a corner it
  slows with it. Clocked by time, a transition ran ahead of the leader at a corner, through
  geometry the planner never checked (a split planned at 1.75 m of separation was commanded at
  0.41 m);
- the reference of a team leader that is not the swarm leader (:meth:`PhaseSchedule.team_reference_at`):
  where the plan puts it at the same progress, i.e. along its team's waypoints from where the
  previous phase left it. Clocking it by the swarm leader's progress rather than by its own time
  keeps the teams where the planner checked them relative to each other: the swarm leader's
  reference stops at every corner of its path, and a team reference flown on its own clock runs
  seconds ahead (in case 1 its trailing vehicle then cut the corner of its team's path to 0.24 m
  from the obstacle).

The supervisor announces epoch ``k`` ahead of its switch step; an agent adopts it at exactly that
step (it computed the same step), after checking that the announced epoch is the one it expects.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from gcs.core.plan import Plan, Vec3, path_altitude_m, transition_progress
from gcs.core.plan_check import phase_positions
from gcs.core.plan_epochs import formation_epoch
from gcs.core.planner import plan_mission
from gcs.core.planner_mission import planner_config_from_mission
from gcs.core.reference import ReferenceSample
from gcs.flight.plan import FlightPlan, flight_plan, whole_step
from protocols.codec import FormationEpoch
from protocols.errors import UserError
from protocols.graph import check_leader_paths
from protocols.mission import Mission

_ARRIVED_M = 1e-9  # reference moves shorter than this count as standing still


def mission_plan(mission: Mission, source: str = "the mission") -> Plan | None:
    """The obstacle plan of ``mission``, or None when it has no obstacles (nothing to plan).

    Raises:
        UserError: the planner found no feasible path (its sentence, "no feasible path: ..."),
            or the planner cannot use the mission.
    """
    if not mission.obstacles:
        return None
    with _PLANS_LOCK:
        cached = _PLANS.get(id(mission))
    if cached is not None and cached[0] is mission:
        return cached[1]
    result = plan_mission(planner_config_from_mission(mission, source), list(mission.obstacles))
    if result.plan is None:
        raise UserError(f"{source}: {result.problem}")
    with _PLANS_LOCK:
        _PLANS[id(mission)] = (mission, result.plan)
        while len(_PLANS) > _PLANS_KEPT:
            _PLANS.pop(next(iter(_PLANS)))
    return result.plan


# Plans made in this process, by mission object: the supervisor's check plans the mission, and then
# every agent of a threads run planned it again on its construction (one after another, before the
# start: 16 more plans of a 16-vehicle obstacle mission). The planner is deterministic and a
# mission is frozen, so one plan serves them all.
_PLANS: dict[int, tuple[Mission, Plan]] = {}
_PLANS_KEPT = 8
_PLANS_LOCK = threading.Lock()


def check_epoch_topology(epoch: FormationEpoch) -> None:
    """Refuse an epoch whose neighbour graph leaves a vehicle without a path to its team leader.

    Raises:
        UserError: naming the epoch and the vehicles that cannot reach a leader.
    """
    ids = sorted(epoch.team_of)
    index = {sysid: i for i, sysid in enumerate(ids)}
    edges = [(index[a], index[b]) for a, b in epoch.edges if a in index and b in index]
    leaders = [index[s] for s in epoch.leader_of_team.values() if s in index]
    report = check_leader_paths(len(ids), edges, leaders)
    if report.unreachable:
        stranded = [ids[i] for i in report.unreachable]
        raise UserError(
            f"formation epoch {epoch.epoch} ({epoch.formation}): vehicles {stranded} have no path "
            "to a team leader in its neighbour graph."
        )


REFORM_AT_GOAL_S = 5.0
"""How long the reference rests at the goal after the last transition is over, before the descent:
the re-formed formation must converge (about 2–3 s from the lag a transition leaves) and hold it
for the metrics' 2 s. With the plain hold at the goal (2 s) a V re-formed from a single file was
still 1.2 m off its slots when the descent began, and the run failed as never converged."""


@dataclass(frozen=True)
class MovingOffsets:
    """The offsets of an epoch at one step, with their rates (ENU, by sysid).

    Attributes:
        offsets_m: offset from the team leader, metres.
        rates_mps: its rate of change, m/s.
        curvatures_mps2: its second derivative, m/s².
    """

    offsets_m: dict[int, Vec3]
    rates_mps: dict[int, Vec3]
    curvatures_mps2: dict[int, Vec3]


@dataclass(frozen=True, eq=False)
class PhaseSchedule:
    """When each phase of a plan takes effect and what it asks of every vehicle (module docstring).

    Build with :meth:`build`; immutable.

    Attributes:
        plan: the obstacle plan.
        flight: the swarm leader's reference and landing schedule (the plan's path).
        period_us: the control period.
        path_start_t_us: the step at which the climb is over and the path begins.
        switch_t_us: the switch step of every phase (epoch), increasing.
        arc_m: the leader's progress ``s`` at every control step from the start, metres, (K,).
        planned_m: where the plan puts every vehicle at those steps, ENU metres, (K, N, 2), columns
            in the order of ``plan.sysids``.
        altitude_m: the planned altitude at those steps, metres (K,): the leader path's at ``arc_m``
            (:func:`gcs.core.plan.path_altitude_m`), which every team flies at (3-D legs).
    """

    plan: Plan
    flight: FlightPlan
    period_us: int
    path_start_t_us: int
    switch_t_us: tuple[int, ...]
    arc_m: np.ndarray
    planned_m: np.ndarray
    altitude_m: np.ndarray

    @classmethod
    def build(cls, mission: Mission, plan: Plan, start_t_us: int) -> PhaseSchedule:
        """The schedule of ``plan`` for a flight starting at ``start_t_us`` (pure).

        Raises:
            UserError: a phase's neighbour graph leaves a vehicle without a path to a leader.
        """
        period = mission.timing.control_period_us
        flight = flight_plan(mission, start_t_us, plan)
        path_start, arc = _progress(flight, plan, period)
        switches = _switch_steps(plan, start_t_us, path_start, arc, period)
        settled = _arc_reached_us(
            plan, start_t_us, arc, plan.phases[-1].trigger_s_m + plan.transition_m, period
        )
        hold_until = whole_step(max(settled, switches[-1]) / 1e6 + REFORM_AT_GOAL_S, period)
        if hold_until > flight.land_t_us:
            flight = flight_plan(mission, start_t_us, plan, hold_until_t_us=hold_until)
            path_start, arc = _progress(flight, plan, period)
        planned = _planned_positions(plan, flight.start_t_us, switches, arc, period)
        altitude = path_altitude_m(plan.leader_path_enu_m, arc)
        schedule = cls(plan, flight, period, path_start, switches, arc, planned, altitude)
        for index in range(len(plan.phases)):
            check_epoch_topology(schedule.epoch(index))
        return schedule

    def epoch(self, index: int) -> FormationEpoch:
        """Epoch ``index``: phase ``index`` of the plan, taking effect at its switch step."""
        return formation_epoch(self.plan, index, self.switch_t_us[index])

    def arc_at(self, t_us: int) -> float:
        """The swarm leader's progress along its path at step ``t_us``, metres (0 before the start)."""
        return float(self.arc_m[self._step(t_us)])

    def offsets_at(self, index: int, t_us: int) -> MovingOffsets:
        """Every vehicle's ENU offset from its team leader in epoch ``index`` at step ``t_us``.

        Fixed within a team flying "enu" offsets once its transition is over; moving along the
        leader's path for "path" and "trail" teams, and during every transition.
        """
        phase = self.plan.phases[index]
        last = len(self.planned_m) - 1
        k = self._step(t_us)
        before, here, ahead = (self.planned_m[min(max(j, 0), last)] for j in (k - 1, k, k + 1))
        column = {sysid: c for c, sysid in enumerate(self.plan.sysids)}
        period_s = self.period_us / 1e6
        offsets: dict[int, Vec3] = {}
        rates: dict[int, Vec3] = {}
        curvatures: dict[int, Vec3] = {}
        for sysid, team in phase.team_of.items():
            i, lead = column[sysid], column[phase.leader_of_team[team]]
            rel = [p[i] - p[lead] for p in (before, here, ahead)]
            rate = (rel[2] - rel[1]) / period_s
            curvature = (rel[2] - 2.0 * rel[1] + rel[0]) / period_s**2
            offsets[sysid] = (float(rel[1][0]), float(rel[1][1]), 0.0)
            rates[sysid] = (float(rate[0]), float(rate[1]), 0.0)
            curvatures[sysid] = (float(curvature[0]), float(curvature[1]), 0.0)
        return MovingOffsets(offsets, rates, curvatures)

    def settled_t_us(self, index: int) -> int:
        """When epoch ``index``'s transition is over and its slots are the phase's own: the step
        the leader's progress reaches the end of the transition (clocked by its travel, so a
        leader slowed at a corner draws a transition out), never before the switch."""
        settled_s = self.plan.phases[index].trigger_s_m + self.plan.transition_m
        return max(
            _arc_reached_us(self.plan, self.flight.start_t_us, self.arc_m, settled_s, self.period_us),
            self.switch_t_us[index],
        )

    def offsets_track(self, index: int, sample_us: int = 200_000) -> dict | None:
        """The moving slots of epoch ``index`` once formed, for ``epochs.jsonl`` (``gcs.results.report``).

        From the end of its transition to the next switch (or the landing), every ``sample_us``;
        None when every team of the phase flies fixed ("enu") offsets.
        """
        phase = self.plan.phases[index]
        if all(frame == "enu" for frame in phase.offsets_frame.values()):
            return None
        first = self.settled_t_us(index)
        end = self.switch_t_us[index + 1] if index + 1 < len(self.switch_t_us) else self.flight.land_t_us
        times = range(first, max(end, first + 1), sample_us)
        samples = [self.offsets_at(index, t_us).offsets_m for t_us in times]
        return {
            "t_s": [t_us / 1e6 for t_us in times],
            "offsets_enu_m": {str(k): [list(s[k]) for s in samples] for k in sorted(phase.team_of)},
        }

    def team_reference_at(self, sysid: int, t_us: int) -> ReferenceSample:
        """The reference of team leader ``sysid`` at step ``t_us``: its planned position at the planned
        altitude (the swarm leader's along its path), with velocity and acceleration from the
        neighbouring steps (ENU, SI)."""
        last = len(self.planned_m) - 1
        k = self._step(t_us)
        column = self.plan.sysids.index(sysid)
        steps = [min(max(j, 0), last) for j in (k - 1, k, k + 1)]
        before, here, ahead = (np.append(self.planned_m[j, column], self.altitude_m[j]) for j in steps)
        period_s = self.period_us / 1e6
        return ReferenceSample(
            here, (ahead - before) / (2.0 * period_s), (ahead - 2.0 * here + before) / period_s**2
        )

    def _step(self, t_us: int) -> int:
        """Index of step ``t_us`` in the tables (the first before the start, the last after them)."""
        k = (t_us - self.flight.start_t_us) // self.period_us
        return int(min(max(k, 0), len(self.arc_m) - 1))


def _progress(flight: FlightPlan, plan: Plan, period_us: int) -> tuple[int, np.ndarray]:
    """The end of the climb and the leader's arc along its path at every step up to the landing.

    The reference is flown rest to rest along straight segments, so the horizontal distance moved
    between two steps is the arc covered (to far below a millimetre at a corner, where it stops).
    Once the reference rests at the goal the arc grows at cruise speed (the plan's convention).
    """
    steps = np.arange(flight.start_t_us, flight.land_t_us + period_us, period_us)
    positions = np.array([flight.cruise.sample(t / 1e6).pos_enu_m for t in steps])
    moved = np.linalg.norm(np.diff(positions[:, :2], axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(moved)])
    resting = steps >= round(flight.cruise.end_s * 1e6)
    if np.any(resting):
        first = int(np.argmax(resting))
        arc[first:] = arc[first] + plan.cruise_speed_mps * (steps[first:] - steps[first]) / 1e6
    at_altitude = np.flatnonzero(np.abs(positions[:, 2] - plan.altitude_m) < 1e-6)
    first_move = np.flatnonzero(arc > _ARRIVED_M)
    candidates = [len(steps) - 1]
    if len(at_altitude):
        candidates.append(int(at_altitude[0]))
    if len(first_move):
        candidates.append(int(first_move[0]) - 1)
    return int(steps[min(candidates)]), arc


def _arc_reached_us(plan: Plan, start_t_us: int, arc: np.ndarray, s_m: float, period_us: int) -> int:
    """The first step at which the leader's progress ``arc`` reaches ``s_m`` (past the table: at
    cruise speed from its last step, as the plan's convention has it after the goal)."""
    reached = np.flatnonzero(arc >= s_m - 1e-9)
    if len(reached):
        return start_t_us + int(reached[0]) * period_us
    beyond_s = (s_m - arc[-1]) / plan.cruise_speed_mps
    return start_t_us + (len(arc) - 1) * period_us + whole_step(beyond_s, period_us)


def _switch_steps(
    plan: Plan, start_t_us: int, path_start_t_us: int, arc: np.ndarray, period_us: int
) -> tuple[int, ...]:
    """Phase 0 at the start; phase k at the first step where the arc reaches its trigger."""
    switches = [start_t_us]
    for phase in plan.phases[1:]:
        t_us = _arc_reached_us(plan, start_t_us, arc, phase.trigger_s_m, period_us)
        switches.append(max(t_us, path_start_t_us, switches[-1] + period_us))
    return tuple(switches)


def _planned_positions(
    plan: Plan, start_t_us: int, switch_t_us: tuple[int, ...], arc: np.ndarray, period_us: int
) -> np.ndarray:
    """Where the plan puts every vehicle at each step, (K, N, 2) (module docstring).

    As :func:`gcs.core.plan_check.rollout`, each phase blends in over the previous positions with
    the common progress of the leader's travel since its trigger, from its switch step on.
    """
    t_us = start_t_us + period_us * np.arange(len(arc))
    positions = phase_positions(plan, plan.phases[0], arc)
    for phase, switch in zip(plan.phases[1:], switch_t_us[1:], strict=True):
        progress = np.where(
            t_us >= switch, transition_progress(arc - phase.trigger_s_m, plan.transition_m), 0.0
        )
        progress = progress[:, None, None]
        if np.any(progress > 0.0):
            positions = positions + progress * (phase_positions(plan, phase, arc) - positions)
    return positions
