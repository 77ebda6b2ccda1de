"""The planner's inputs taken from a mission file (``protocols.mission.Mission``).

Kept apart from the planner so that the planner's core depends only on plain numbers, and so
that the supervisor, the ``check`` command and the tests derive the same configuration.
"""

from __future__ import annotations

import numpy as np

from gcs.core.planner import PlannerConfig
from protocols.errors import UserError
from protocols.mission import Mission

_LINE_FORMATION = "line"
TRACKING_ALLOWANCE_M = 0.25
"""How far the planner allows a vehicle to fly off its planned path, metres, on top of the obstacle
margin. A plan that hugs the inflated boundary is flown off it: followers in single file cut
corners by 0.1-0.2 m, so user missions planned at 1.06 and 1.07 m flew 0.85 and 0.94 m against a
1 m margin (issue 11)."""


SEPARATION_ALLOWANCE_M = 0.15
"""How much nearer than planned two vehicles may fly while their relative position changes, metres:
the planner keeps such pairs (in a transition, a file turning a corner, a split or a merge) this
much above the minimum separation. The largest loss of pair distance, commanded minus flown, of a
moving pair commanded within 1 m of the minimum on the planner's measurement flights was 0.09 m
(docs/DESIGN.md, "The planner"). Rigid pairs keep the minimum alone: their losses are the control
loop's (0.05 m within 1 m of the minimum; 0.26 m for a 2.5 m pair of a ring braking at its goal)."""


def planner_config_from_mission(mission: Mission, source: str = "the mission") -> PlannerConfig:
    """Build the planner configuration of ``mission``.

    The leader is the first leader of the file; its horizontal path starts above its initial
    position (the climb is vertical), passes the reference waypoints and ends at the last of
    them (``reference.goal_m`` when the mission gives a goal), at the top of the climb (or the
    first point's altitude without one) and then climbing to each point's own altitude.
    The file spacing is that of a formation named ``line`` when the mission has one, else the
    least distance between two slots of the default formation. The obstacle margin covers the
    vehicle's body (vehicle radius 0).

    Raises:
        UserError: the mission has no leader, or a reference the planner cannot use.
    """
    leaders = mission.leader_ids()
    if not leaders:
        raise UserError(f"{source}: vehicles: the planner needs one vehicle with role: leader.")
    leader = leaders[0]
    sysids = mission.system_ids()
    offsets = mission.formation_offsets()
    nominal = np.array([offsets[s][:2] - offsets[leader][:2] for s in sysids], dtype=float)
    points = mission.reference.points_m()
    goal = points[-1]
    start = mission.vehicle(leader).initial_position_m
    altitude = mission.reference.climb_altitude_m or points[0][2]
    line = mission.formations.get(_LINE_FORMATION)
    if line is not None and getattr(line, "spacing_m", None):
        spacing = float(line.spacing_m)
    else:
        d = np.linalg.norm(nominal[:, None] - nominal[None], axis=-1)
        spacing = float(np.min(d[np.triu_indices(len(sysids), k=1)])) if len(sysids) > 1 else 1.0
    return PlannerConfig(
        sysids=sysids,
        leader=leader,
        start_enu_m=(float(start[0]), float(start[1])),
        goal_enu_m=(float(goal[0]), float(goal[1])),
        via_enu_m=tuple((float(p[0]), float(p[1])) for p in points[:-1]),
        altitude_m=float(altitude),
        stop_altitudes_m=(float(altitude), *(float(p[2]) for p in points)),
        nominal_offsets_m=tuple((float(x), float(y)) for x, y in nominal),
        spacing_m=spacing,
        min_separation_m=mission.safety.min_separation_m,
        safety_margin_m=mission.safety.obstacle_margin_m,
        vehicle_radius_m=0.0,
        detection_range_m=mission.planner.detection_range_m,
        look_ahead_m=mission.planner.look_ahead_m,
        cruise_speed_mps=mission.reference.cruise_speed_mps,
        rotate_with_heading=mission.rotate_with_heading,
        nominal_name=mission.default_formation,
        nominal_edges=mission.edges(),
        cost=mission.planner.cost,
        tracking_allowance_m=TRACKING_ALLOWANCE_M,
        separation_allowance_m=SEPARATION_ALLOWANCE_M,
    )
