"""The obstacle plan as data: what the mission supervisor executes and what the formation epochs carry.

A :class:`Plan` is the swarm leader's path plus a sequence of :class:`Phase` objects, each taking
effect when the swarm leader has flown ``trigger_s_m`` metres along that path. A phase says who is
in which team, who leads each team, every vehicle's offset from its team leader, the consensus
edges, and the waypoints of every team that is not led by the swarm leader. Execution semantics,
which :mod:`gcs.core.plan_check` models and verifies:

- The swarm leader flies ``leader_path_enu_m`` at ``cruise_speed_mps`` in every phase, and hovers
  at its last point once there (phases may trigger after that, by distance flown, which then
  means time × cruise speed after arrival).
- A vehicle leading a team other than the swarm leader's flies that team's waypoints at cruise
  speed, from its position at the phase's start, beginning when the phase takes effect.
- Every other vehicle holds ``offsets_m`` from its team leader: fixed ENU offsets when its team's
  ``offsets_frame`` is ``"enu"``; offsets in the team leader's path frame (x along its heading,
  y to the left) when ``"path"``; and when ``"trail"`` (single file), the point of the team
  leader's path ``-x`` metres behind the team leader (y is 0), so that a file follows exactly where
  its leader flew. Before the start of a path the trail continues straight back along its first
  direction; a trail stops where its leader stops.
- At a phase change every vehicle moves from where the previous phase put it to where the new
  one puts it within ``transition_m`` of leader travel (transition time × cruise speed), all with
  the same progress :func:`transition_progress` of the leader's travel since the trigger (eased,
  so that the moves start and end at rest). The plan is checked under exactly that model, and
  flown under it (``gcs.flight.switching`` clocks the progress by the leader's travel too: clocked
  by time, a transition ran ahead of a leader slowed at a corner and a user's mission planned at
  1.75 m of separation was commanded 0.41 m).

Vehicles are named by MAVLink system id. Positions are ENU metres; arc lengths are horizontal, and
the altitude along a path is linear in them between its points (:func:`path_altitude_m`), so that
the legs between waypoints at different altitudes climb (3-D legs) while the planning stays planar.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

OffsetFrame = Literal["enu", "path", "trail"]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Phase:
    """One formation epoch of the plan.

    Attributes:
        formation: name of the formation ("diamond", "line", "split-ready", "split", or one of
            those followed by " stage i/n" for an intermediate step of a staged transition).
        trigger_s_m: distance flown by the swarm leader along its path when this phase takes
            effect, metres.
        trigger_enu_m: the swarm leader's planned position at that moment, ENU metres.
        team_of: team number per vehicle (sysid → team); team 0 is the swarm leader's.
        leader_of_team: team number → sysid of its leader.
        offsets_m: sysid → offset from its team leader (0 for team leaders), metres, in its
            team's ``offsets_frame``; z is 0.
        offsets_frame: team → "enu" (offsets fixed in the world), "path" (rotating with the
            team leader's heading) or "trail" (x metres behind along the team leader's path).
        edges: undirected consensus edges (sysid pairs, smaller first); every vehicle has a path
            along them to its team leader.
        team_waypoints_enu_m: team → waypoints for each team not led by the swarm leader, flown
            from the phase's start; team 0 keeps flying the plan's leader path.
        cause: one sentence saying why the swarm switches here.
    """

    formation: str
    trigger_s_m: float
    trigger_enu_m: Vec3
    team_of: dict[int, int]
    leader_of_team: dict[int, int]
    offsets_m: dict[int, Vec3]
    offsets_frame: dict[int, OffsetFrame]
    edges: tuple[tuple[int, int], ...]
    team_waypoints_enu_m: dict[int, tuple[Vec3, ...]]
    cause: str


@dataclass(frozen=True)
class Plan:
    """A feasible plan: the swarm leader's path and the phases along it.

    Attributes:
        sysids: the vehicles, in the order of the mission.
        leader: sysid of the swarm leader (leader of team 0 in every phase).
        altitude_m: altitude where the path begins (the top of the climb), metres (ENU z); along the
            path it is ``leader_path_enu_m``'s z (:func:`path_altitude_m`).
        cruise_speed_mps: speed along the paths, m/s.
        transition_m: leader travel over which a phase change completes, metres.
        leader_path_enu_m: the swarm leader's smoothed, collision-free path.
        phases: the phases in trigger order; the first triggers at 0.
        cost_m: the total distance flown by all vehicles (the cost that chose between
            candidate topologies), metres.
        min_clearance_m: least vehicle–obstacle clearance over the whole plan (model above), metres.
        min_separation_m: least vehicle–vehicle distance over the whole plan, metres.
    """

    sysids: tuple[int, ...]
    leader: int
    altitude_m: float
    cruise_speed_mps: float
    transition_m: float
    leader_path_enu_m: tuple[Vec3, ...]
    phases: tuple[Phase, ...]
    cost_m: float = 0.0
    min_clearance_m: float = float("inf")
    min_separation_m: float = float("inf")


@dataclass(frozen=True)
class PlanResult:
    """The planner's answer: a plan, or a sentence saying why there is none.

    Attributes:
        plan: the plan when one exists.
        problem: "" when feasible, otherwise a sentence starting "no feasible path: " that the CLI
            can show before take-off.
    """

    plan: Plan | None
    problem: str = ""

    @property
    def feasible(self) -> bool:
        """True when a plan exists."""
        return self.plan is not None


def transition_progress(travel_m: ArrayLike, transition_m: float) -> NDArray[np.float64]:
    """How far a phase change has come after the swarm leader travelled ``travel_m`` since its trigger.

    A quintic easing of ``travel_m / transition_m`` clipped to [0, 1]: 0 before the trigger, 1 from
    one transition on, with zero rate and curvature at both ends, so that the vehicles' slots
    start and stop moving smoothly and can be tracked without lag.
    """
    x = np.clip(np.asarray(travel_m, dtype=float) / transition_m, 0.0, 1.0)
    return x**3 * (10.0 + x * (-15.0 + 6.0 * x))


def path_altitude_m(path_enu_m: Sequence[Vec3], s_m: ArrayLike) -> NDArray[np.float64]:
    """The altitude of a path at horizontal arc lengths ``s_m``, metres: linear in the arc between
    its points, held before its start and past its end (a leader hovers at its goal's altitude)."""
    points = np.asarray(path_enu_m, dtype=float).reshape(-1, 3)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1))])
    return np.interp(np.asarray(s_m, dtype=float), arc, points[:, 2])
