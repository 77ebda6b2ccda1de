"""The hold epoch an agent announces when an unmapped obstacle blocks the flight, and the re-plan after it.

Both are pure, so that every agent and the supervisor agree without more messages than the hold
epoch itself:

- :func:`hold_epoch`: the vehicle that saw the obstacle at step ``t`` announces epoch
  ``program.next_free_epoch``, taking effect ``(N + 1)`` control steps later (N vehicles): the
  HOLDING flag it publishes spreads one hop a step through the neighbours' lockstep states, so
  every agent knows a hold is coming before that step and waits for the epoch there, and the whole
  swarm holds at the same step. The epoch keeps the formation, teams and graph in force then, its
  offsets fixed where the program puts them, and gives every team leader's waypoint as the point
  where its braking reference comes to rest.
- :func:`replan`: once the swarm has held for ``safety.hold_s``, the flight goes on with a new
  program planned from where the swarm holds, with the unmapped obstacles within detection range
  of it now on the map, through the waypoints it had not yet reached; its epochs follow the hold's.
  When that is not possible (no feasible path, a swarm split into teams or caught mid-transition, a
  swarm that lost vehicles before: :mod:`gcs.flight.loss`) the reason is returned and the swarm lands
  where it is.
"""

from __future__ import annotations

import math
import threading

import numpy as np
from pydantic import ValidationError

from gcs.core.braking import BrakingReference
from gcs.core.path_heading import rotated_offsets
from gcs.flight.plan import reference_profile
from gcs.flight.program import FlightProgram
from gcs.flight.switching import mission_plan
from protocols.codec import FormationEpoch, encode_epoch
from protocols.errors import UserError
from protocols.geometry import obstacle_clearance
from protocols.mission import Mission

# Re-plans computed in this process: (mission it was for, result), oldest first.
_REPLANS: dict[tuple, tuple[Mission, FlightProgram | str]] = {}
_REPLANS_KEPT = 8
_REPLANS_LOCK = threading.Lock()
_SAME_OFFSET_M = 0.01  # offsets closer than this to the nominal ones count as the nominal formation


def hold_epoch(program: FlightProgram, t_us: int, cause: str) -> FormationEpoch:
    """The hold epoch announced at step ``t_us`` (module docstring)."""
    mission = program.mission
    switch = t_us + (len(mission.vehicles) + 1) * mission.timing.control_period_us
    return held_epoch(program, program.next_free_epoch, switch, switch, cause)


def held_epoch(
    program: FlightProgram, number: int, brake_t_us: int, switch_t_us: int, cause: str
) -> FormationEpoch:
    """Epoch ``number``, switching at ``switch_t_us``, of a swarm that holds ``program``'s formation
    as it is at ``brake_t_us``: the epoch in force then, its offsets fixed there, every team leader's
    waypoint the point where its reference braked from ``brake_t_us`` comes to rest."""
    base = program.epoch(program.number_at(brake_t_us))
    moving = program.offsets_at(base.epoch, brake_t_us)
    offsets = base.offsets_enu_m if moving is None else moving.offsets_m
    max_decel = reference_profile(program.mission).max_acc_mps2
    rest: dict[int, tuple[tuple[float, float, float], ...]] = {}
    for team, leader in sorted(base.leader_of_team.items()):
        reference = program.reference_of(leader, True, brake_t_us)
        assert reference is not None
        point = BrakingReference.from_sample(reference, brake_t_us / 1e6, max_decel).rest_pos_enu_m
        rest[team] = ((float(point[0]), float(point[1]), float(point[2])),)
    return FormationEpoch(
        epoch=number,
        formation=base.formation,
        switch_t_us=switch_t_us,
        team_of=dict(base.team_of),
        leader_of_team=dict(base.leader_of_team),
        offsets_enu_m={k: (float(v[0]), float(v[1]), float(v[2])) for k, v in offsets.items()},
        edges=base.edges,
        team_waypoints_enu_m=rest,
        cause=cause,
    )


def replan(
    program: FlightProgram, hold: FormationEpoch, resume_t_us: int, cause: str | None = None
) -> FlightProgram | str:
    """The program flown from ``resume_t_us`` after ``hold``, or why there is none (module docstring).

    ``cause`` None re-plans after an unmapped obstacle: only with a newly seen obstacle on the map.
    Otherwise the flight simply goes on from the hold (a partition healed: :mod:`gcs.flight.partition`),
    its first epoch saying ``cause``.

    Pure, and the same for every agent of a process (they share the mission object): it is computed
    once per process and hold. Each agent computing it again on the one step-driver thread held
    every agent's step for the sum (4 × 0.2-0.3 s for the unmapped-obstacle mission), long enough
    under load for neighbours to time out at the hold.
    """
    key = (
        id(program.mission),
        program.first_epoch,
        program.flight.start_t_us,
        encode_epoch(hold),
        resume_t_us,
        cause,
    )
    with _REPLANS_LOCK:
        cached = _REPLANS.get(key)
    if cached is not None and cached[0] is program.mission:
        return cached[1]
    result = _replan(program, hold, resume_t_us, cause)
    with _REPLANS_LOCK:
        _REPLANS[key] = (program.mission, result)
        while len(_REPLANS) > _REPLANS_KEPT:
            _REPLANS.pop(next(iter(_REPLANS)))
    return result


def _replan(
    program: FlightProgram, hold: FormationEpoch, resume_t_us: int, cause: str | None
) -> FlightProgram | str:
    mission = program.mission
    if program.lost:  # the mission would bring them back (its vehicles, its leader)
        return (
            f"vehicles {sorted(program.lost)} were lost before the hold; re-planning without them is not done"
        )
    if len(hold.leader_of_team) > 1:
        return f"the swarm held split into {len(hold.leader_of_team)} teams; re-planning rejoins no teams"
    heading = held_heading(mission, hold)
    if hold.formation != mission.default_formation or heading is None:
        return f"the swarm held in formation {hold.formation!r}, not its nominal one"
    rest = np.asarray(hold.team_waypoints_enu_m[0][0], dtype=float)
    positions = {s: rest + np.asarray(hold.offsets_enu_m[s], dtype=float) for s in hold.offsets_enu_m}
    try:
        replanned, seen = _mission_from_hold(mission, positions, rest, heading)
    except ValidationError as error:
        items = error.errors()
        problems = [text for item in items for _, text in item.get("ctx", {}).get("problems", ())]
        return "from where the swarm holds, " + "; ".join(problems or [item["msg"] for item in items])
    if cause is None:
        if not seen:
            return "no unmapped obstacle is within detection range of where the swarm holds"
        cause = f"re-planned from the hold with {seen} more obstacle{'s' if seen != 1 else ''} on the map"
    try:
        plan = mission_plan(replanned, "the re-plan")
        return FlightProgram.build(replanned, plan, resume_t_us, hold.epoch + 1, cause)
    except UserError as error:
        return str(error).replace("\n", " ")


def held_heading(mission: Mission, hold: FormationEpoch) -> float | None:
    """The heading (rad) the nominal formation is turned by in ``hold``'s offsets: 0 unless the
    formation turns with the path (``rotate_with_heading``); None when the offsets are not the
    nominal formation (another formation, a transition), within ``_SAME_OFFSET_M``."""
    nominal = mission.formation_offsets()
    leader = hold.leader_of_team[0]
    if set(nominal) != set(hold.offsets_enu_m):
        return None
    relative = {s: np.subtract(nominal[s], nominal[leader]) for s in nominal}
    heading = 0.0
    if mission.rotate_with_heading:
        widest = max(sorted(relative), key=lambda s: float(np.hypot(*relative[s][:2])))
        held = hold.offsets_enu_m[widest]
        heading = math.atan2(held[1], held[0]) - math.atan2(relative[widest][1], relative[widest][0])
    turned, _, _ = rotated_offsets({s: tuple(map(float, v)) for s, v in relative.items()}, heading, 0.0, 0.0)
    drift = max(float(np.linalg.norm(np.subtract(hold.offsets_enu_m[s], turned[s]))) for s in nominal)
    return math.remainder(heading, math.tau) if drift <= _SAME_OFFSET_M else None


def _mission_from_hold(
    mission: Mission, positions: dict[int, np.ndarray], rest_m: np.ndarray, heading_rad: float
) -> tuple[Mission, int]:
    """The mission as it stands at the hold, and how many obstacles it has newly on its map: starts
    where the vehicles hold, the unmapped obstacles seen from there on the map, the waypoints not
    yet reached still to fly (:func:`remaining_waypoints`; the leader holds at ``rest_m``), and,
    when the formation turns with the path, every vehicle facing the held ``heading_rad`` (the
    formation's heading starts from the leader's initial yaw).

    An unmapped obstacle is seen when it is within the detection range of a vehicle's hold
    position. The climb altitude is the hold's, so the new flight has no climb.

    Raises:
        ValidationError: the mission is not valid from there (a vehicle within the margin of an
            obstacle, say); the planner is not even tried.
    """
    points = np.array([positions[s] for s in sorted(positions)])
    seen = [
        o
        for o in mission.unmapped_obstacles
        if float(obstacle_clearance(points, [o]).min()) <= mission.planner.detection_range_m
    ]
    document = mission.model_dump(mode="json")
    for vehicle in document["vehicles"]:
        vehicle["initial_position_m"] = [float(c) for c in positions[vehicle["system_id"]]]
        if mission.rotate_with_heading:
            vehicle["initial_yaw_deg"] = math.degrees(heading_rad)
    document["obstacles"] = [*document["obstacles"], *(o.model_dump(mode="json") for o in seen)]
    document["unmapped_obstacles"] = [
        o.model_dump(mode="json") for o in mission.unmapped_obstacles if all(o is not s for s in seen)
    ]
    document["reference"]["climb_altitude_m"] = float(rest_m[2])
    if mission.reference.waypoints_m is not None:
        document["reference"]["waypoints_m"] = remaining_waypoints(mission, rest_m)
    return Mission.model_validate(document), len(seen)


def remaining_waypoints(mission: Mission, rest_m: np.ndarray) -> list[list[float]]:
    """The waypoints of ``mission`` still to fly from ``rest_m``, where its leader holds: those after
    the leg of its path (the climb from the leader's start, then leg by leg through the waypoints)
    nearest to ``rest_m``, the earliest leg on a tie. A swarm that held on a leg has that leg's end
    still ahead of it; the goal always is."""
    waypoints = np.asarray(mission.reference.points_m(), dtype=float)
    start = np.asarray(mission.vehicle(mission.leader_ids()[0]).initial_position_m, dtype=float)
    climb = mission.reference.climb_altitude_m
    prefix = [start] if climb is None else [start, np.array([start[0], start[1], climb])]
    path = np.vstack([*prefix, waypoints])
    legs = [(path[k], path[k + 1]) for k in range(len(path) - 1)]
    nearest = min(range(len(legs)), key=lambda k: (_distance_to_leg(rest_m, *legs[k]), k))
    first = max(nearest + 1 - len(prefix), 0)
    return [[float(c) for c in point] for point in waypoints[first:]]


def _distance_to_leg(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from ``point`` to the segment ``a``–``b`` (a point when they coincide)."""
    ab = b - a
    length2 = float(ab @ ab)
    u = 0.0 if length2 == 0.0 else min(max(float((point - a) @ ab) / length2, 0.0), 1.0)
    return float(np.linalg.norm(point - (a + u * ab)))
