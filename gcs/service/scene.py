"""What the live view draws that does not move: obstacles and their margin, the planned path, the
vehicles' names, roles and slots, the geofence. The same for a run in flight and for a replay.

Everything is ENU metres in the mission frame, as plain JSON-ready data: the page draws what it
is given and knows nothing of missions.
"""

from __future__ import annotations

from gcs.flight.plan import NOMINAL_START_T_US
from gcs.flight.program import FlightProgram
from gcs.flight.switching import mission_plan
from protocols.codec import FormationEpoch
from protocols.mission import Mission
from protocols.world import Circle, Obstacle, Polygon, Segment


def obstacle_shape(obstacle: Obstacle, unmapped: bool) -> dict:
    """One obstacle as the page draws it (``kind`` and its geometry, ENU metres)."""
    shape: dict = {"kind": obstacle.kind, "unmapped": unmapped, "height_m": obstacle.height_m}
    if isinstance(obstacle, Circle):
        shape.update(center_m=list(obstacle.center_m), radius_m=obstacle.radius_m)
    elif isinstance(obstacle, Segment):
        shape.update(
            start_m=list(obstacle.start_m), end_m=list(obstacle.end_m), thickness_m=obstacle.thickness_m
        )
    elif isinstance(obstacle, Polygon):
        shape.update(vertices_m=[list(v) for v in obstacle.vertices_m])
    return shape


def epoch_summary(epoch: FormationEpoch) -> dict:
    """The parts of a formation epoch the view shows: teams, leaders and slots (ENU offsets)."""
    return {
        "epoch": epoch.epoch,
        "formation": epoch.formation,
        "switch_t_us": epoch.switch_t_us,
        "team_of": {str(s): t for s, t in epoch.team_of.items()},
        "leader_of_team": {str(t): s for t, s in epoch.leader_of_team.items()},
        "offsets_enu_m": {str(s): list(o) for s, o in epoch.offsets_enu_m.items()},
        "cause": epoch.cause,
    }


def mission_scene(mission: Mission, mission_name: str) -> dict:
    """The static scene of a mission (module docstring).

    The planned path is each team's waypoints of every planned epoch, from the leaders' starts: the
    same plan every agent and the supervisor compute (a re-plan after an unmapped obstacle is not
    in it; the epochs the run announces say what was flown).
    """
    plan = mission_plan(mission, mission_name)
    program = FlightProgram.build(mission, plan, NOMINAL_START_T_US)
    epochs = program.epochs()
    paths = []
    for epoch in epochs:
        for team, waypoints in epoch.team_waypoints_enu_m.items():
            leader = epoch.leader_of_team[team]
            start = list(mission.vehicle(leader).initial_position_m)
            path = [start, *[list(w) for w in waypoints]]
            if path not in paths:
                paths.append(path)
    fence = mission.safety.geofence
    return {
        "swarm": mission.swarm,
        "mission": mission_name,
        "vehicles": [
            {
                "sysid": v.system_id,
                "name": v.name,
                "role": v.role,
                "start_m": list(v.initial_position_m),
            }
            for v in mission.vehicles
        ],
        "obstacles": [obstacle_shape(o, False) for o in mission.obstacles]
        + [obstacle_shape(o, True) for o in mission.unmapped_obstacles],
        "obstacle_margin_m": mission.safety.obstacle_margin_m,
        "geofence": None if fence is None else {"min_m": list(fence.min_m), "max_m": list(fence.max_m)},
        "paths_m": paths,
        "epochs": [epoch_summary(e) for e in epochs],
        "control_period_us": mission.timing.control_period_us,
        "link_loss_timeout_s": mission.safety.link_loss_timeout_s,
    }
