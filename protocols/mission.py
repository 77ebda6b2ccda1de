"""The mission file: one frozen, validated description of a swarm flight, and what the GCS asks of it.

A mission is loaded once (:func:`load_mission`) and is valid by construction: field checks are
pydantic's, cross-field checks (protocols/mission_checks.py) run in the model's own validator, so
a :class:`Mission` built in code is held to the same rules as one read from a file. Sections are
in protocols/mission_models.py; obstacles, wind and home are the models of protocols/world.py.

Frames and units: ENU metres in the mission frame, degrees in the file, radians in code. Vehicles
are identified by MAVLink system id in every accessor; in the file they may be named by name.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Self

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from protocols import graph
from protocols.errors import UserError
from protocols.mavlink_profile import MAX_VEHICLES
from protocols.mission_checks import mission_problems
from protocols.mission_derive import (
    effective_model,
    formation_offsets,
    leader_indices,
    topology_edges,
    vehicle_index,
)
from protocols.mission_file import Document, describe, format_path, read_mission_document, resolve_location
from protocols.mission_models import (
    MAX_FORMATIONS,
    NAME_PATTERN,
    SITL,
    AutopilotSettings,
    CompleteTopology,
    Formation,
    FrameSettings,
    Gains,
    Outputs,
    Planner,
    Reference,
    Safety,
    Section,
    SilenceFault,
    Timing,
    Topology,
    Vehicle,
    VehicleModel,
    Zenoh,
)
from protocols.world import MAX_OBSTACLES, Home, Obstacle, Wind, World

FloatArray = NDArray[np.float64]


class MissionError(UserError):
    """A mission file that cannot be used; ``problems`` holds one line per problem.

    The message's first line names the file and the count; each further line is
    ``file:line: field.path: what is wrong``.
    """

    def __init__(self, source: str, problems: list[str]) -> None:
        count = len(problems)
        header = f"{source}: the mission is not valid ({count} problem{'s' if count != 1 else ''}):"
        super().__init__("\n".join([header, *(f"  {line}" for line in problems)]))
        self.problems = tuple(problems)


class Mission(Section):
    """A whole mission. See missions/paper-s1-diamond.yaml for a commented example.

    Attributes:
        swarm: the swarm's id, used in zenoh key expressions (letters, digits, ``_``, ``-``).
        vehicles: the vehicles; their order is the order of every index-based array.
        formations: named formations (offsets in the formation frame; the first leader's is zero).
        default_formation: the formation flown at start; may be left out when there is only one.
        rotate_with_heading: offsets turn with the leader's yaw ψ (formation frame x = its
            heading); otherwise the formation frame is the ENU mission frame.
        topology: the neighbour graph of the consensus (default: complete).
        reference: the leaders' reference path.
        obstacles, wind, home: the world (protocols/world.py models). ``obstacles`` is the map:
            what the planner knows before take-off.
        unmapped_obstacles: obstacles that are in the world (the built-in SITL has them, vehicles
            crash into them) but not on the map: the planner does not know them, and a vehicle
            detects one in flight once it comes within ``planner.detection_range_m``. One that
            blocks the planned flight makes the swarm hold, re-plan from there and fly on, or
            land where it is when there is no plan (the run then fails saying why).
        gains, safety, timing, outputs, planner, zenoh: see their models.
        faults: faults the built-in SITL injects (a vehicle that goes silent in flight), to test
            how the swarm copes.
        vehicle_model: mass and thrust of every vehicle, where its own ``model`` leaves a field out.
        frame: where the mission frame sits on the Earth, and the start-position tolerance.
        autopilot: how the autopilots are treated (profile, parameters, readiness).
    """

    swarm: Annotated[str, Field(pattern=NAME_PATTERN, max_length=64)]
    vehicles: Annotated[list[Vehicle], Field(min_length=1, max_length=MAX_VEHICLES)]
    formations: Annotated[
        dict[Annotated[str, Field(pattern=NAME_PATTERN, max_length=64)], Formation],
        Field(min_length=1, max_length=MAX_FORMATIONS),
    ]
    default_formation: Annotated[str, Field(max_length=64)] = ""
    rotate_with_heading: bool = False
    topology: Topology = CompleteTopology(kind="complete")
    reference: Reference
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    unmapped_obstacles: list[Obstacle] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    wind: Wind = Field(default_factory=Wind)
    home: Home = Field(default_factory=Home)
    gains: Gains = Gains()
    safety: Safety = Safety()
    timing: Timing = Timing()
    outputs: Outputs = Outputs()
    planner: Planner = Planner()
    zenoh: Zenoh = Zenoh()
    faults: list[SilenceFault] = Field(default_factory=list, max_length=MAX_VEHICLES)
    vehicle_model: VehicleModel = VehicleModel()
    frame: FrameSettings = FrameSettings()
    autopilot: AutopilotSettings = AutopilotSettings()

    @model_validator(mode="before")
    @classmethod
    def _only_formation_is_default(cls, data: object) -> object:
        if isinstance(data, dict) and not data.get("default_formation"):
            formations = data.get("formations")
            if isinstance(formations, dict) and len(formations) == 1:
                return {**data, "default_formation": next(iter(formations))}
        return data

    @model_validator(mode="after")
    def _cross_field(self) -> Self:
        problems = mission_problems(self)
        if problems:
            raise PydanticCustomError(
                "mission_cross_field",
                "{summary}",
                {
                    "summary": "; ".join(f"{format_path(path)}: {text}" for path, text in problems),
                    "problems": problems,
                },
            )
        return self

    # --- accessors for the GCS, the planner and the SITL (pure) ---

    def system_ids(self) -> tuple[int, ...]:
        """System ids in file order (the order of every index-based array)."""
        return tuple(vehicle.system_id for vehicle in self.vehicles)

    def vehicle(self, system_id: int) -> Vehicle:
        """The vehicle with this system id.

        Raises:
            UserError: no vehicle has it.
        """
        for vehicle in self.vehicles:
            if vehicle.system_id == system_id:
                return vehicle
        raise UserError(f"the mission of swarm {self.swarm} has no vehicle with system id {system_id}.")

    def silences(self) -> dict[int, float]:
        """The simulated time (s) each faulty vehicle goes silent at, by system id (``faults``)."""
        return {
            self.vehicles[vehicle_index(self.vehicles, f.vehicle)].system_id: f.silent_at_s
            for f in self.faults
        }

    def leader_ids(self) -> tuple[int, ...]:
        """System ids of the initial leaders, in file order."""
        return tuple(self.vehicles[i].system_id for i in leader_indices(self.vehicles))

    def model_of(self, system_id: int) -> VehicleModel:
        """Mass and thrust of one vehicle: its own ``model`` field by field, else ``vehicle_model``.

        A None field means "read it from the vehicle's parameters" (built-in SITL only).
        """
        return effective_model(self.vehicle_model, self.vehicle(system_id).model)

    def formation_offsets(self, name: str | None = None) -> dict[int, FloatArray]:
        """Offsets (3,) in the formation frame, metres, by system id, of formation ``name``.

        Args:
            name: a formation of the mission; None is the default formation.

        Raises:
            UserError: no formation has that name.
        """
        key = name or self.default_formation
        if key not in self.formations:
            raise UserError(
                f"the mission has no formation {key!r}; it has {', '.join(sorted(self.formations))}."
            )
        offsets, _ = formation_offsets(self.vehicles, self.formations[key], ())
        return {vehicle.system_id: offsets[i].copy() for i, vehicle in enumerate(self.vehicles)}

    def edges(self) -> tuple[tuple[int, int], ...]:
        """The neighbour graph's undirected edges as system id pairs (lower first), sorted."""
        offsets, _ = formation_offsets(self.vehicles, self.formations[self.default_formation], ())
        edges, _ = topology_edges(self.vehicles, self.topology, offsets, ())
        ids = self.system_ids()
        return tuple(sorted((min(ids[a], ids[b]), max(ids[a], ids[b])) for a, b in edges))

    def neighbours(self) -> dict[int, frozenset[int]]:
        """Each vehicle's neighbours (system ids) in the mission's topology."""
        result: dict[int, set[int]] = {system_id: set() for system_id in self.system_ids()}
        for a, b in self.edges():
            result[a].add(b)
            result[b].add(a)
        return {system_id: frozenset(ids) for system_id, ids in result.items()}

    def topology_report(self) -> graph.TopologyReport:
        """λ2 and the leader-path check of the mission's topology (indices in file order)."""
        ids = self.system_ids()
        index = {system_id: i for i, system_id in enumerate(ids)}
        edges = [(index[a], index[b]) for a, b in self.edges()]
        return graph.check_leader_paths(len(ids), edges, leader_indices(self.vehicles))

    def world(self) -> World:
        """The world of the built-in SITL: obstacles, wind, home, and its vehicles' start poses.

        Only vehicles with ``connection: sitl`` are simulated; the SITL's vehicle index i is
        system id i + 1, which the validation guarantees.
        """
        simulated = sorted((v for v in self.vehicles if v.connection == SITL), key=lambda v: v.system_id)
        return World(
            obstacles=[*self.obstacles, *self.unmapped_obstacles],
            wind=self.wind,
            home=self.home,
            initial_positions_m=[v.initial_position_m for v in simulated],
            initial_yaw_deg=[v.initial_yaw_deg for v in simulated],
        )

    def summary(self) -> str:
        """One line: swarm, vehicles, leaders, default formation, topology λ2 and min eig, obstacles, goal."""
        leaders = ", ".join(self.vehicle(i).name for i in self.leader_ids())
        report = self.topology_report()
        goal = tuple(round(c, 3) for c in self.reference.points_m()[-1])
        unmapped = f" (+{len(self.unmapped_obstacles)} unmapped)" if self.unmapped_obstacles else ""
        return (
            f"swarm {self.swarm}: {len(self.vehicles)} vehicles, leaders {leaders}, "
            f"formation {self.default_formation} ({len(self.formations)} defined), "
            f"topology {self.topology.kind} λ2={report.lambda2:.3f} min eig(L+G^L)={report.min_eig:.3f}, "
            f"{len(self.obstacles)} obstacle{'s' if len(self.obstacles) != 1 else ''}{unmapped}, goal {goal}"
        )


def _problem_lines(document: Document, error: ValidationError) -> list[str]:
    lines = []
    for item in error.errors():
        if item["type"] == "mission_cross_field":
            for path, text in item["ctx"]["problems"]:
                lines.append(describe(document, tuple(path), text))
            continue
        location = resolve_location(document.data, item["loc"])
        message = item["msg"].removeprefix("Value error, ")
        if item["type"] == "missing" and location and isinstance(location[-1], int):
            message = f"the list is too short: item [{location[-1]}] is missing"
        if item["type"] == "extra_forbidden":
            message = "unknown field (check its spelling; the schema is printed by `swarm-gcs schema`)"
        lines.append(describe(document, location, message))
    return lines


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission file (YAML, or JSON when it ends in ``.json``).

    Raises:
        MissionError: the file does not validate; ``problems`` lists every problem, each naming
            the file, the line where known, and the field path.
        UserError: the file is missing, unreadable, empty or not YAML/JSON.
    """
    document = read_mission_document(path)
    try:
        return Mission.model_validate(document.data)
    except ValidationError as error:
        raise MissionError(str(document.path), _problem_lines(document, error)) from None
