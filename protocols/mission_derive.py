"""What a mission's sections mean for its vehicles: references resolved, offsets and edges by index.

Vehicles are indexed in file order (index i is ``vehicles[i]``). These functions tolerate bad
input: each returns what it could derive together with the problems it met, as
``(field path, sentence)`` pairs, so that validation can report every problem at once and the
accessors of a valid mission can use the same code.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from protocols import formations, graph
from protocols.mission_models import (
    CompleteTopology,
    CustomFormation,
    EdgesTopology,
    Formation,
    NearestTopology,
    RingTopology,
    Topology,
    Vehicle,
    VehicleModel,
    VehicleRef,
)

FloatArray = NDArray[np.float64]
Path = tuple[str | int, ...]
Problem = tuple[Path, str]


def vehicle_index(vehicles: Sequence[Vehicle], ref: VehicleRef) -> int | None:
    """Index of the vehicle named ``ref``, or with system id ``ref`` (an int, or digits in a string)."""
    for index, vehicle in enumerate(vehicles):
        if ref in (vehicle.name, vehicle.system_id):
            return index
        if isinstance(ref, str) and ref.isdigit() and int(ref) == vehicle.system_id:
            return index
    return None


def effective_model(shared: VehicleModel, own: VehicleModel | None) -> VehicleModel:
    """A vehicle's mass and thrust: each field of its own ``model`` where given, else the shared one."""
    if own is None:
        return shared
    return VehicleModel(
        mass_kg=own.mass_kg if own.mass_kg is not None else shared.mass_kg,
        max_thrust_n=own.max_thrust_n if own.max_thrust_n is not None else shared.max_thrust_n,
    )


def leader_indices(vehicles: Sequence[Vehicle]) -> list[int]:
    """Indices of the vehicles whose initial role is leader, in file order."""
    return [i for i, vehicle in enumerate(vehicles) if vehicle.role == "leader"]


def _unknown(ref: VehicleRef) -> str:
    return f"no vehicle has the name or system id {ref!r}"


def _slot_order(
    vehicles: Sequence[Vehicle], slots: list[VehicleRef] | None, path: Path
) -> tuple[list[int], list[Problem]]:
    leaders = leader_indices(vehicles)
    if slots is None:
        return leaders + [i for i in range(len(vehicles)) if i not in leaders], []
    problems: list[Problem] = []
    order: list[int] = []
    for k, ref in enumerate(slots):
        index = vehicle_index(vehicles, ref)
        if index is None:
            problems.append(((*path, "slots", k), _unknown(ref)))
        elif index in order:
            problems.append(((*path, "slots", k), f"vehicle {vehicles[index].name} has two slots"))
        else:
            order.append(index)
    missing = [vehicles[i].name for i in range(len(vehicles)) if i not in order]
    if missing and not problems:
        problems.append(((*path, "slots"), f"every vehicle needs a slot; missing: {', '.join(missing)}"))
    return order, problems


def formation_offsets(
    vehicles: Sequence[Vehicle], formation: Formation, path: Path
) -> tuple[FloatArray, list[Problem]]:
    """Offsets (n, 3) in the formation frame, metres, row i for ``vehicles[i]``; NaN rows where unknown.

    Args:
        vehicles: the mission's vehicles.
        formation: one named formation.
        path: the formation's field path, for the problems.
    """
    n = len(vehicles)
    offsets = np.full((n, 3), np.nan)
    problems: list[Problem] = []
    if isinstance(formation, CustomFormation):
        for ref, offset in formation.offsets_m.items():
            index = vehicle_index(vehicles, ref)
            if index is None:
                problems.append(((*path, "offsets_m", ref), _unknown(ref)))
            elif not np.isnan(offsets[index, 0]):
                problems.append(
                    ((*path, "offsets_m", ref), f"vehicle {vehicles[index].name} has two offsets")
                )
            else:
                offsets[index] = offset
        for index in np.flatnonzero(np.isnan(offsets[:, 0])):
            vehicle = vehicles[index]
            problems.append(
                (
                    (*path, "offsets_m"),
                    f"no offset for vehicle {vehicle.name} (system id {vehicle.system_id})",
                )
            )
        return offsets, problems
    order, problems = _slot_order(vehicles, formation.slots, path)
    if order:
        generated = formations.generate(
            formation.kind,
            len(order),
            formation.spacing_m,
            heading_rad=math.radians(formation.heading_deg),
            columns=formation.columns,
        )
        offsets[order] = generated
    return offsets, problems


def topology_edges(
    vehicles: Sequence[Vehicle], topology: Topology, default_offsets: FloatArray, path: Path
) -> tuple[list[graph.Edge], list[Problem]]:
    """The neighbour graph's undirected edges by vehicle index, sorted, each once.

    Args:
        vehicles: the mission's vehicles.
        topology: the topology section.
        default_offsets: (n, 3) offsets of the default formation, for ``nearest_k``.
        path: the topology's field path, for the problems.
    """
    n = len(vehicles)
    problems: list[Problem] = []
    if isinstance(topology, CompleteTopology):
        return graph.complete_edges(n), problems
    if isinstance(topology, RingTopology):
        return graph.ring_edges(n), problems
    if isinstance(topology, NearestTopology):
        if np.isnan(default_offsets).any():
            return [], problems  # the formation's own problem is reported where it is
        return graph.nearest_k_edges(default_offsets, topology.k), problems
    assert isinstance(topology, EdgesTopology)
    edges: set[graph.Edge] = set()
    for k, (ref_a, ref_b) in enumerate(topology.edges):
        a, b = vehicle_index(vehicles, ref_a), vehicle_index(vehicles, ref_b)
        for side, (ref, index) in enumerate(((ref_a, a), (ref_b, b))):
            if index is None:
                problems.append(((*path, "edges", k, side), _unknown(ref)))
        if a is None or b is None:
            continue
        if a == b:
            problems.append(((*path, "edges", k), f"vehicle {vehicles[a].name} cannot neighbour itself"))
            continue
        edges.add((min(a, b), max(a, b)))
    return sorted(edges), problems
