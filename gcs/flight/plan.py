"""What every agent and the supervisor derive from the mission alone, so that they agree without a
message: the start step convention, the leader's reference and landing schedule, the feed-forward
order (hops to a leader) of an epoch, and the control step's configuration.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from gcs.core.consensus import leader_hops
from gcs.core.gains import AccelerationLimits, ControlConfig, FormationGains, PositionGains, observer_for
from gcs.core.plan import Plan
from gcs.core.reference import LeaderReference, ReferenceProfile, ReferenceSample
from gcs.core.stability import scheduled_for
from protocols.codec import FormationEpoch
from protocols.mission import Mission
from protocols.thrust_vector import ThrustLimits

NOMINAL_START_T_US = 5_000_000
"""Simulated time of the first flight step when every vehicle is ready in time (the usual case).

A fixed start makes two runs of a mission identical to the microsecond whatever the wall-clock
time preflight took (agents as threads or as processes alike); the simulator idles at real time
before it, so this leaves a few seconds of wall time for connecting and preflight. A swarm that
takes longer starts later (see ``gcs.run.supervisor``).
"""
HOLD_AT_GOAL_S = 2.0
"""How long the leader's reference rests at the goal before the descent (the goal is judged there)."""
SETTLE_ON_GROUND_S = 1.0
"""Time after the reference touches down before the vehicles are switched to LAND and disarm."""


@dataclass(frozen=True)
class FlightPlan:
    """The leader reference and the landing schedule, the same in every agent for one mission.

    Attributes:
        cruise: climb then the path to the goal (held at the goal after it ends).
        descent: the vertical descent to the ground at the goal.
        start_t_us: the first flight step (epoch 0's switch time).
        land_t_us: when the descent starts: the judged flight ends here (the ``land`` phase).
        touchdown_t_us: when every vehicle switches to LAND.
    """

    cruise: LeaderReference
    descent: LeaderReference
    start_t_us: int
    land_t_us: int
    touchdown_t_us: int

    def reference_at(self, t_us: int) -> ReferenceSample:
        """The leader reference at simulated time ``t_us``."""
        t_s = t_us / 1e6
        return self.cruise.sample(t_s) if t_us < self.land_t_us else self.descent.sample(t_s)


def reference_profile(mission: Mission) -> ReferenceProfile:
    """Speeds of every leader reference of the mission (the swarm leader's and team leaders')."""
    reference = mission.reference
    return ReferenceProfile(
        cruise_speed_mps=reference.cruise_speed_mps,
        climb_speed_mps=reference.climb_speed_mps,
        descent_speed_mps=reference.climb_speed_mps,
    )


def flight_plan(
    mission: Mission, start_t_us: int, plan: Plan | None = None, *, hold_until_t_us: int = 0
) -> FlightPlan:
    """The flight plan of the mission's (first) leader starting at ``start_t_us``.

    Pure: every agent and the supervisor derive it from the mission alone, so they agree on the
    landing step without exchanging a message.

    Args:
        mission: the validated mission.
        start_t_us: the first flight step.
        plan: the obstacle plan, when the mission has obstacles: the leader then flies the plan's
            collision-free path (after the climb) instead of the mission's waypoints.
        hold_until_t_us: the descent starts no earlier than this (a formation switch still to
            settle after the leader reached the goal).
    """
    reference = mission.reference
    leader = mission.vehicle(mission.leader_ids()[0])
    profile = reference_profile(mission)
    waypoints = reference.points_m() if plan is None else np.asarray(plan.leader_path_enu_m[1:])
    cruise = LeaderReference(
        leader.initial_position_m,
        waypoints,
        profile,
        t0_s=start_t_us / 1e6,
        climb_altitude_m=reference.climb_altitude_m,
    )
    land_t_us = max(
        whole_step(cruise.end_s + HOLD_AT_GOAL_S, mission.timing.control_period_us), hold_until_t_us
    )
    descent = LeaderReference(
        cruise.end_pos_enu_m, np.zeros((0, 3)), profile, t0_s=land_t_us / 1e6, land_altitude_m=0.0
    )
    touchdown_t_us = whole_step(descent.end_s + SETTLE_ON_GROUND_S, mission.timing.control_period_us)
    return FlightPlan(cruise, descent, start_t_us, land_t_us, touchdown_t_us)


def leader_hops_of(epoch: FormationEpoch, pinned: Iterable[int] | None = None) -> dict[int, int]:
    """Hops from every vehicle of an epoch to its nearest leader over the epoch's neighbour graph.

    A follower feeds forward only the accelerations of neighbours with fewer hops (upstream), which
    keeps the feed-forward acyclic (see ``gcs.core.consensus.leader_hops``). The leaders are
    ``pinned`` (every vehicle given a reference: :meth:`gcs.flight.program.FlightProgram.pinned`),
    by default the epoch's team leaders.
    """
    ids = sorted(epoch.team_of)
    index = {sysid: i for i, sysid in enumerate(ids)}
    edges = [(index[a], index[b]) for a, b in epoch.edges if a in index and b in index]
    sources = epoch.leader_of_team.values() if pinned is None else pinned
    leaders = sorted({index[sysid] for sysid in sources if sysid in index})
    hops = leader_hops(len(ids), edges, leaders)
    return {sysid: int(hops[index[sysid]]) for sysid in ids}


def whole_step(t_s: float, period_us: int) -> int:
    """The first control step at or after ``t_s`` seconds, in microseconds."""
    return -(-round(t_s * 1e6) // period_us) * period_us


def control_config(mission: Mission, mass_kg: float, max_thrust_n: float) -> ControlConfig:
    """The control step's configuration from the mission's gains and safety limits.

    The acceleration bounds keep the control core's defaults; tilt and thrust come from the mission;
    the relay depth of corrections is scheduled for the mission's topology (``gcs.core.stability``).
    """
    position = mission.gains.position
    formation = mission.gains.formation
    safety = mission.safety
    config = ControlConfig(
        thrust=ThrustLimits(
            mass_kg=mass_kg,
            max_thrust_n=max_thrust_n * safety.max_thrust_fraction,
            max_tilt_rad=float(np.deg2rad(safety.max_tilt_deg)),
        ),
        position=PositionGains(
            k7=position.k7,
            k8=position.k8,
            k9=position.k9,
            k10=position.k10,
            k11=position.k11,
            k12=position.k12,
        ),
        formation=FormationGains(
            lam=formation.lambda_per_s, eta=formation.eta_mps2, k=formation.k_per_s, phi=formation.phi_mps
        ),
        acceleration=AccelerationLimits(),
        rotate_offsets_with_heading=mission.rotate_with_heading,
        observer=observer_for(mission.gains.disturbance_tau_s),
    )
    return scheduled_for(mission, config)
