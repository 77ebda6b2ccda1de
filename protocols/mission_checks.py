"""Cross-field checks of a mission: everything a field alone cannot say, every problem collected.

Each check returns ``(field path, sentence)`` problems; :func:`mission_problems` runs them all,
so that a person fixing a file sees every problem in one go rather than one per attempt.

The checks read a mission through :class:`MissionFields`, the sections they need typed with the
models of protocols/mission_models.py and protocols/world.py, so this module does not import
protocols/mission.py (whose ``Mission`` validator runs these checks): the import goes one way.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any, Protocol

import numpy as np

from protocols import graph
from protocols.geometry import obstacle_clearance
from protocols.mission_derive import (
    Path,
    Problem,
    effective_model,
    formation_offsets,
    leader_indices,
    topology_edges,
    vehicle_index,
)
from protocols.mission_models import (
    SITL,
    Formation,
    Reference,
    Safety,
    SilenceFault,
    Timing,
    Topology,
    Vehicle,
    VehicleModel,
)
from protocols.world import Obstacle

# A rate's period may differ from a whole number of control periods by this fraction (rates
# such as 0.2 Hz are not exact in binary).
_RATE_TOLERANCE = 1e-6
_GRAVITY_MPS2 = 9.81


class MissionFields(Protocol):
    """The sections of a mission the checks read; ``protocols.mission.Mission`` has them all."""

    @property
    def vehicles(self) -> list[Vehicle]: ...
    @property
    def vehicle_model(self) -> VehicleModel: ...
    @property
    def formations(self) -> dict[str, Formation]: ...
    @property
    def default_formation(self) -> str: ...
    @property
    def rotate_with_heading(self) -> bool: ...
    @property
    def topology(self) -> Topology: ...
    @property
    def reference(self) -> Reference: ...
    @property
    def obstacles(self) -> list[Obstacle]: ...
    @property
    def unmapped_obstacles(self) -> list[Obstacle]: ...
    @property
    def safety(self) -> Safety: ...
    @property
    def timing(self) -> Timing: ...
    @property
    def faults(self) -> list[SilenceFault]: ...

    def model_dump(self) -> dict[str, Any]:
        """Every field as plain data (pydantic's ``model_dump``), the embedded models included."""
        ...


def _non_finite(value: object, path: Path) -> Iterator[Path]:
    if isinstance(value, float) and not math.isfinite(value):
        yield path
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _non_finite(item, (*path, key))
    elif isinstance(value, list | tuple):
        for index, item in enumerate(value):
            yield from _non_finite(item, (*path, index))


def check_finite(mission: MissionFields) -> list[Problem]:
    """Every number in the mission, the embedded world models included, is finite."""
    return [(path, "expected a finite number") for path in _non_finite(mission.model_dump(), ())]


def check_vehicles(mission: MissionFields) -> list[Problem]:
    """Unique system ids and names, a leader, SITL numbering, and a known mass and thrust."""
    problems: list[Problem] = []
    vehicles = mission.vehicles
    for field in ("system_id", "name"):
        first: dict[object, int] = {}
        for index, vehicle in enumerate(vehicles):
            value = getattr(vehicle, field)
            if value in first:
                problems.append(
                    (
                        ("vehicles", index, field),
                        f"{field} {value!r} is already used by vehicles[{first[value]}]",
                    )
                )
            first.setdefault(value, index)
    leaders = leader_indices(vehicles)
    if not leaders:
        problems.append(
            (
                ("vehicles",),
                "no vehicle has role 'leader'; the swarm needs one (the first is the swarm leader)",
            )
        )
    sitl_ids = sorted(v.system_id for v in vehicles if v.connection == SITL)
    if sitl_ids and sitl_ids != list(range(1, len(sitl_ids) + 1)):
        problems.append(
            (
                ("vehicles",),
                f"the built-in SITL numbers its vehicles 1..{len(sitl_ids)}, but the SITL vehicles "
                f"have system ids {sitl_ids}",
            )
        )
    return problems


def check_vehicle_models(mission: MissionFields) -> list[Problem]:
    """Attached vehicles have a mass and a maximum thrust; every given thrust lifts its mass."""
    problems: list[Problem] = []
    vehicles = mission.vehicles
    for index, vehicle in enumerate(vehicles):
        model = effective_model(mission.vehicle_model, vehicle.model)
        if vehicle.connection != SITL and (model.mass_kg is None or model.max_thrust_n is None):
            problems.append(
                (
                    ("vehicles", index, "model"),
                    f"vehicle {vehicle.name} is attached over {vehicle.connection!r}: give mass_kg and "
                    f"max_thrust_n (here or in vehicle_model), real autopilots do not report them",
                )
            )
    reported: set[Path] = set()
    for index, vehicle in enumerate(vehicles):
        model = effective_model(mission.vehicle_model, vehicle.model)
        path: Path = ("vehicles", index, "model") if vehicle.model is not None else ("vehicle_model",)
        if model.mass_kg is None or model.max_thrust_n is None or path in reported:
            continue
        weight = model.mass_kg * _GRAVITY_MPS2
        if model.max_thrust_n <= weight:
            reported.add(path)
            problems.append(
                (
                    path,
                    f"max_thrust_n {model.max_thrust_n} N cannot lift the weight {weight:.3f} N "
                    f"of mass_kg {model.mass_kg} (give a larger max_thrust_n)",
                )
            )
    return problems


def check_formations(mission: MissionFields) -> list[Problem]:
    """Every formation places every vehicle, the first leader at the origin; the default exists."""
    problems: list[Problem] = []
    if mission.default_formation not in mission.formations:
        wanted = (
            f"no formation named {mission.default_formation!r}" if mission.default_formation else "missing"
        )
        problems.append(
            (
                ("default_formation",),
                f"{wanted}; name one of the formations: {', '.join(sorted(mission.formations))}",
            )
        )
    leaders = leader_indices(mission.vehicles)
    for name, formation in mission.formations.items():
        offsets, found = formation_offsets(mission.vehicles, formation, ("formations", name))
        problems.extend(found)
        if leaders and np.isfinite(offsets[leaders[0]]).all() and np.any(offsets[leaders[0]] != 0.0):
            leader = mission.vehicles[leaders[0]]
            problems.append(
                (
                    ("formations", name),
                    f"the leader {leader.name} must have the zero offset, "
                    f"not {tuple(offsets[leaders[0]].tolist())}",
                )
            )
    return problems


def check_formation_separation(mission: MissionFields) -> list[Problem]:
    """No two slots of any formation are closer than ``safety.min_separation_m``.

    A formation flown as written keeps its slots' distances (a rotation with the heading does not
    change them), so slots closer than the minimum are a separation breach on every step the
    formation is held: a 4-vehicle line at 0.77 m spacing flew at 0.77 m against 1.5 m. Every
    formation is checked, not only the default, since the planner may switch to any of them.
    """
    separation = mission.safety.min_separation_m
    vehicles = mission.vehicles
    problems: list[Problem] = []
    for name, formation in mission.formations.items():
        offsets, found = formation_offsets(vehicles, formation, ("formations", name))
        if found:
            continue  # reported by check_formations
        gaps = np.linalg.norm(offsets[:, None, :] - offsets[None, :, :], axis=-1)
        for i, j in zip(*np.triu_indices(len(vehicles), k=1), strict=True):
            if gaps[i, j] < separation:
                problems.append(
                    (
                        ("formations", name),
                        f"the slots of {vehicles[i].name} and {vehicles[j].name} are {gaps[i, j]:.2f} m "
                        f"apart; safety.min_separation_m is {separation} m (spread the slots, e.g. a "
                        f"larger spacing_m, or lower min_separation_m)",
                    )
                )
    return problems


def check_topology(mission: MissionFields) -> list[Problem]:
    """The neighbour graph's references resolve and every vehicle has a path to some leader."""
    vehicles = mission.vehicles
    default = mission.formations.get(mission.default_formation)
    if default is None:
        return []  # reported by check_formations
    offsets, _ = formation_offsets(vehicles, default, ())
    edges, problems = topology_edges(vehicles, mission.topology, offsets, ("topology",))
    leaders = leader_indices(vehicles)
    if problems or not leaders or (np.isnan(offsets).any() and mission.topology.kind == "nearest_k"):
        return problems
    report = graph.check_leader_paths(len(vehicles), edges, leaders)
    if not report.ok:
        names = ", ".join(
            f"{vehicles[i].name} (system id {vehicles[i].system_id})" for i in report.unreachable
        )
        problems.append(
            (
                ("topology",),
                f"no path to a leader from {names}, so the interaction matrix is singular; "
                f"add edges that join them to a leader",
            )
        )
    return problems


def _obstacle_problems(
    mission: MissionFields, points: list[tuple[Path, str, tuple[float, ...]]], *, unmapped: bool = False
) -> list[Problem]:
    margin = mission.safety.obstacle_margin_m
    problems: list[Problem] = []
    if not points:
        return problems
    xyz = np.array([point for _, _, point in points])
    obstacles = mission.unmapped_obstacles if unmapped else mission.obstacles
    name = "unmapped obstacle" if unmapped else "obstacle"
    for k, obstacle in enumerate(obstacles):
        clearance = obstacle_clearance(xyz, [obstacle])[:, 0]
        for (path, what, point), value in zip(points, clearance, strict=True):
            if value < margin:
                problems.append(
                    (
                        path,
                        f"{what} {tuple(point)} is {'inside' if value < 0 else f'{value:.2f} m from'} "
                        f"{name} {k} ({obstacle.kind}); obstacle_margin_m is {margin} m",
                    )
                )
    return problems


def check_geometry(mission: MissionFields) -> list[Problem]:
    """Starts apart, starts (and goals, of mapped ones) clear of inflated obstacles, inside the geofence."""
    problems: list[Problem] = []
    vehicles = mission.vehicles
    points: list[tuple[Path, str, tuple[float, ...]]] = [
        (("vehicles", i, "initial_position_m"), f"the start of {v.name}", v.initial_position_m)
        for i, v in enumerate(vehicles)
    ]
    reference = mission.reference
    field = "goal_m" if reference.goal_m is not None else "waypoints_m"
    for k, point in enumerate(reference.points_m()):
        path: Path = ("reference", field) if reference.goal_m is not None else ("reference", field, k)
        points.append((path, "the leader's goal" if reference.goal_m is not None else f"waypoint {k}", point))
    default = mission.formations.get(mission.default_formation)
    goal_points = list(points)
    if default is not None and not mission.rotate_with_heading:
        # The followers' slots at the goal are fixed in the mission frame only without rotation.
        offsets, _ = formation_offsets(vehicles, default, ())
        goal = np.asarray(reference.points_m()[-1])
        for i, vehicle in enumerate(vehicles):
            if vehicle.role == "follower" and np.isfinite(offsets[i]).all():
                slot = tuple((goal + offsets[i]).tolist())
                goal_points.append((("reference", field), f"the goal slot of {vehicle.name}", slot))
    problems.extend(_obstacle_problems(mission, goal_points))
    # An unmapped obstacle may block the goal (the flight then holds); a start inside one is no world.
    problems.extend(_obstacle_problems(mission, points[: len(vehicles)], unmapped=True))
    separation = mission.safety.min_separation_m
    starts = np.array([v.initial_position_m for v in vehicles])
    for i in range(len(vehicles)):
        for j in range(i + 1, len(vehicles)):
            distance = float(np.linalg.norm(starts[i] - starts[j]))
            if distance < separation:
                problems.append(
                    (
                        ("vehicles", j, "initial_position_m"),
                        f"{vehicles[j].name} starts {distance:.2f} m from {vehicles[i].name}; "
                        f"min_separation_m is {separation} m",
                    )
                )
    fence = mission.safety.geofence
    if fence is not None:
        for path, what, point in points:
            if not fence.contains(point):
                problems.append((path, f"{what} {tuple(point)} is outside the geofence"))
    return problems


def check_timing(mission: MissionFields) -> list[Problem]:
    """Control period a whole number of physics steps; every rate a whole number of control periods."""
    timing = mission.timing
    problems: list[Problem] = []
    if timing.control_period_us % timing.physics_step_us:
        problems.append(
            (
                ("timing", "control_period_us"),
                f"{timing.control_period_us} µs is not a whole multiple of physics_step_us "
                f"{timing.physics_step_us} µs",
            )
        )
    if problems:
        return problems  # every rate would be wrong against a wrong control period
    control_hz = 1e6 / timing.control_period_us
    for name, rate_hz in timing.telemetry_rates_hz.items():
        periods = control_hz / rate_hz
        if periods < 1.0 - _RATE_TOLERANCE or abs(periods - round(periods)) > _RATE_TOLERANCE * periods:
            problems.append(
                (
                    ("timing", "telemetry_rates_hz", name),
                    f"{rate_hz} Hz does not divide the control rate {control_hz:g} Hz into a whole "
                    f"number of control periods",
                )
            )
    return problems


def check_faults(mission: MissionFields) -> list[Problem]:
    """Each fault names a simulated vehicle, at most once."""
    problems: list[Problem] = []
    seen: set[int] = set()
    for k, fault in enumerate(mission.faults):
        index = vehicle_index(mission.vehicles, fault.vehicle)
        path: Path = ("faults", k, "vehicle")
        if index is None:
            problems.append((path, f"{fault.vehicle!r} is not a vehicle of the mission"))
        elif mission.vehicles[index].connection != SITL:
            problems.append(
                (
                    path,
                    f"{mission.vehicles[index].name} is not simulated; only the built-in SITL injects faults",
                )
            )
        elif index in seen:
            problems.append((path, f"{mission.vehicles[index].name} already has a fault"))
        else:
            seen.add(index)
    return problems


CHECKS = (
    check_finite,
    check_vehicles,
    check_vehicle_models,
    check_formations,
    check_formation_separation,
    check_topology,
    check_geometry,
    check_timing,
    check_faults,
)


def mission_problems(mission: MissionFields) -> list[Problem]:
    """Every cross-field problem of a mission whose fields are individually valid."""
    return [problem for check in CHECKS for problem in check(mission)]
