"""Formation epochs (``protocols.codec.FormationEpoch``) from the phases of a plan.

The supervisor announces phase k of a :class:`~gcs.core.plan.Plan` as epoch k. What the epoch
cannot carry, and how it is handled here:

- A phase triggers by the distance the swarm leader has flown along its path; in lockstep that
  is a time, ``path_start_t_us + trigger_s_m / cruise_speed`` (:func:`trigger_time_us`).
- Offsets of a "path" or "trail" team change with the team leader's heading and progress; the
  epoch carries them in ENU as they are when the phase settles (its trigger plus one transition),
  and :func:`phase_offsets_enu` gives them at any other point for agents that track them live.
- Edges are undirected in the plan and directed ("i listens to j") in the epoch: both directions.
- Team 0's waypoints are the plan's leader path; other teams' are the phase's own.
"""

from __future__ import annotations

import numpy as np

from gcs.core.plan import Phase, Plan, Vec3
from gcs.core.plan_check import phase_positions
from protocols.codec import FormationEpoch


def trigger_time_us(plan: Plan, phase: Phase, path_start_t_us: int) -> int:
    """Simulated time at which ``phase`` takes effect, the leader having set off at ``path_start_t_us``."""
    return int(path_start_t_us + round(1e6 * phase.trigger_s_m / plan.cruise_speed_mps))


def phase_offsets_enu(plan: Plan, phase: Phase, s_m: float) -> dict[int, Vec3]:
    """Each vehicle's ENU offset from its team leader where ``phase`` puts them at leader arc ``s_m``."""
    positions = phase_positions(plan, phase, np.array([s_m]))[0]
    column = {sysid: k for k, sysid in enumerate(plan.sysids)}
    offsets = {}
    for sysid, team in phase.team_of.items():
        rel = positions[column[sysid]] - positions[column[phase.leader_of_team[team]]]
        offsets[sysid] = (float(rel[0]), float(rel[1]), 0.0)
    return offsets


def formation_epoch(plan: Plan, index: int, switch_t_us: int) -> FormationEpoch:
    """Epoch ``index`` announcing ``plan.phases[index]``, taking effect at ``switch_t_us``."""
    phase = plan.phases[index]
    waypoints = {0: plan.leader_path_enu_m, **phase.team_waypoints_enu_m}
    return FormationEpoch(
        epoch=index,
        formation=phase.formation,
        switch_t_us=switch_t_us,
        team_of=phase.team_of,
        leader_of_team=phase.leader_of_team,
        offsets_enu_m=phase_offsets_enu(plan, phase, phase.trigger_s_m + plan.transition_m),
        edges=tuple(sorted({pair for a, b in phase.edges for pair in ((a, b), (b, a))})),
        team_waypoints_enu_m=waypoints,
        cause=phase.cause,
    )
