"""The consensus reference of Eq. 6–10: where a vehicle should be, from its neighbours' states.

Vehicle i with neighbours Nᵢ and formation offsets dᵢ₀ (so dᵢⱼ = dᵢ₀ − dⱼ₀) takes

* follower: ``x̄ᵢᵈ = (1/|Nᵢ|) Σⱼ (xⱼ + dᵢⱼ)``;
* leader, pinned to its reference r: ``x̄ᵢᵈ = (w Σⱼ (xⱼ + dᵢⱼ) + r + dᵢ₀) / (w |Nᵢ| + 1)``,
  with the paper's Eq. 8 at ``w = 1`` and pure tracking of ``r + dᵢ₀`` at ``w = 0``.

The same average of the neighbours' velocities gives ``v̄ᵢᵈ``. The fed-forward acceleration
``āᵢᵈ``, which lets a vehicle move with the formation instead of behind it, departs from a literal
time derivative of Eq. 8 in two places, both to keep the feed-forward graph acyclic:

* a follower averages the accelerations commanded by its *upstream* neighbours only (fewer hops
  to a leader, :func:`leader_hops`). Averaging every neighbour closes a loop on any two-way edge:
  j's command reacts to i's motion and i feeds it back a control period later, with a loop gain
  near one. On the SITL a single file of five (a chain) kept its altitudes oscillating by
  ±0.35 m at hover that way; fed forward upstream only, it settles.
* a leader feeds forward its reference's ``r̈`` only. Its neighbours' commands already contain
  its own (they follow it); averaging them back (complete graph, w = 1) sustained an 8 s
  circling of the whole swarm of ±0.25 m on the SITL.

What a vehicle publishes for its downstream neighbours to feed forward is its achieved command
(the formation's acceleration plus its own correction) only within :data:`CORRECTION_HOPS` of a
leader; farther away it relays the acceleration it fed forward itself
(:func:`passes_on_correction`).

At consensus (every ``xⱼ = r + dⱼ₀``) each ``x̄ᵢᵈ`` is exactly the vehicle's slot ``r + dᵢ₀``.
Whether a topology lets every vehicle reach a leader is checked by ``protocols.graph``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.core.reference import ReferenceSample

FloatArray = NDArray[np.float64]


def leader_hops(count: int, edges: Iterable[tuple[int, int]], leaders: Iterable[int]) -> NDArray[np.int64]:
    """Hop distance of every vehicle to its nearest leader over undirected ``edges`` (−1: none).

    A follower's upstream neighbours are those with fewer hops than itself; feeding forward only
    their accelerations makes the feed-forward graph acyclic (see :func:`consensus_reference`).
    """
    table: list[list[int]] = [[] for _ in range(count)]
    for a, b in edges:
        table[a].append(b)
        table[b].append(a)
    hops = np.full(count, -1, dtype=np.int64)
    frontier = deque(sorted(set(leaders)))
    for leader in frontier:
        hops[leader] = 0
    while frontier:
        i = frontier.popleft()
        for j in table[i]:
            if hops[j] < 0:
                hops[j] = hops[i] + 1
                frontier.append(j)
    return hops


CORRECTION_HOPS = 4
"""Followers fewer hops than this from a leader pass their own correction on in what they publish.

Passing commands on sums into a vehicle's feed-forward the correction of every vehicle on its way
to the leader, each a control period older per hop, so the gain on an error the formation shares
grows with the hop count. A 128-vehicle grid with each vehicle's 4 nearest as neighbours (17 hops)
overshot its 3 m climb to 4.07 m and kept a ±0.5 m vertical wave until vehicles 10–12, 22–24, 35
and 36 hit the ground at 3.5 m/s in the descent. Beyond this many hops a follower relays the
acceleration it fed forward instead (its upstream neighbours' average), so no feed-forward holds
more than three followers' corrections: the same grid then climbs to at most 3.14 m and lands.
No follower of the paper's formations (four vehicles) or of the five-vehicle formations of the
closed-loop tests has a neighbour downstream of it this far out, so what they feed forward is
unchanged, and so is the quicker convergence that upstream corrections give a short chain (they
carry it along as one body). This is the deepest relay; per graph it is scheduled down to where
the swarm's closed loop is stable (``gcs.core.stability.stable_relay_depth``): on a ring, the
corrections passed down both branches closed a loop through the branches' far end that grew an
oscillation.
"""


def passes_on_correction(hops_to_leader: int, depth: int = CORRECTION_HOPS) -> bool:
    """Whether a vehicle this many hops from its leader publishes its achieved command (True) or
    relays the acceleration it fed forward (False) for its downstream neighbours' feed-forward.

    ``depth`` is the relay depth, at most :data:`CORRECTION_HOPS`: on a graph whose closed loop
    that depth makes unstable (a ring) it is scheduled lower (``gcs.core.stability``)."""
    return hops_to_leader < depth


Vector3 = tuple[float, float, float]
NeighbourRow = tuple[Vector3, Vector3, Vector3, Vector3, bool]
"""One neighbour for :func:`consensus_target`: position, velocity, commanded acceleration, offset
dⱼ₀ (ENU), and whether it is upstream."""


def consensus_target(
    own_offset_m: Vector3,
    neighbours: Sequence[NeighbourRow],
    leader_reference: tuple[Vector3, Vector3, Vector3] | None = None,
    leader_neighbour_weight: float = 1.0,
) -> tuple[Vector3, Vector3, Vector3]:
    """The consensus reference ``(x̄ᵢᵈ, v̄ᵢᵈ, āᵢᵈ)`` of Eq. 8 on plain floats (ENU, SI).

    The control step's form of :func:`consensus_reference` (same arguments, rows of 3-tuples): a
    vehicle has a handful of neighbours, for which a loop over floats costs a fraction of numpy's
    per-call overhead.

    Raises:
        ValueError: a follower without neighbours, or without an upstream one.
    """
    ox, oy, oz = own_offset_m
    px = py = pz = vx = vy = vz = ax = ay = az = 0.0
    upstream_count = 0
    for pos, vel, acc, offset, upstream in neighbours:
        px += pos[0] + (ox - offset[0])  # xⱼ + dᵢⱼ, dᵢⱼ = dᵢ₀ − dⱼ₀
        py += pos[1] + (oy - offset[1])
        pz += pos[2] + (oz - offset[2])
        vx += vel[0]
        vy += vel[1]
        vz += vel[2]
        if upstream:
            ax += acc[0]
            ay += acc[1]
            az += acc[2]
            upstream_count += 1
    count = len(neighbours)
    if leader_reference is None:
        if count == 0:
            raise ValueError("a follower needs at least one neighbour to form a consensus reference")
        if upstream_count == 0:
            raise ValueError("a follower needs one upstream flag per neighbour, at least one of them set")
        return (
            (px / count, py / count, pz / count),
            (vx / count, vy / count, vz / count),
            (ax / upstream_count, ay / upstream_count, az / upstream_count),
        )
    ref_pos, ref_vel, ref_acc = leader_reference
    w = float(leader_neighbour_weight)
    norm = w * count + 1.0
    return (
        (
            (w * px + ref_pos[0] + ox) / norm,
            (w * py + ref_pos[1] + oy) / norm,
            (w * pz + ref_pos[2] + oz) / norm,
        ),
        ((w * vx + ref_vel[0]) / norm, (w * vy + ref_vel[1]) / norm, (w * vz + ref_vel[2]) / norm),
        (ref_acc[0], ref_acc[1], ref_acc[2]),
    )


def consensus_reference(
    own_offset_m: ArrayLike,
    neighbour_pos_enu_m: ArrayLike,
    neighbour_vel_enu_mps: ArrayLike,
    neighbour_acc_enu_mps2: ArrayLike,
    neighbour_offsets_m: ArrayLike,
    *,
    neighbour_upstream: ArrayLike | None = None,
    leader_reference: ReferenceSample | None = None,
    leader_neighbour_weight: float = 1.0,
) -> ReferenceSample:
    """The consensus reference ``(x̄ᵢᵈ, v̄ᵢᵈ, āᵢᵈ)`` of Eq. 8 for one vehicle, ENU.

    Args:
        own_offset_m: this vehicle's offset dᵢ₀ (3,), already in ENU (rotated if the mission asks).
        neighbour_pos_enu_m: (K, 3) neighbours' positions at this step.
        neighbour_vel_enu_mps: (K, 3) their velocities.
        neighbour_acc_enu_mps2: (K, 3) their commanded accelerations (fed forward by a follower).
        neighbour_offsets_m: (K, 3) their offsets dⱼ₀ in ENU.
        neighbour_upstream: (K,) flags, True for a neighbour closer to a leader than this vehicle
            (see :func:`leader_hops`); a follower averages only their accelerations.
            None: all neighbours (the plain average, which loops on graphs with cycles).
        leader_reference: the reference r(t) if this vehicle is a leader; None for a follower.
        leader_neighbour_weight: ``w`` of the leader form (ignored for a follower).

    Raises:
        ValueError: a follower without neighbours (it has nothing to agree with), or mismatched shapes.
    """
    own = np.asarray(own_offset_m, dtype=float).reshape(3)
    pos = np.asarray(neighbour_pos_enu_m, dtype=float).reshape(-1, 3)
    vel = np.asarray(neighbour_vel_enu_mps, dtype=float).reshape(-1, 3)
    acc = np.asarray(neighbour_acc_enu_mps2, dtype=float).reshape(-1, 3)
    offsets = np.asarray(neighbour_offsets_m, dtype=float).reshape(-1, 3)
    count = pos.shape[0]
    if not vel.shape[0] == acc.shape[0] == offsets.shape[0] == count:
        raise ValueError("neighbour positions, velocities, accelerations and offsets must have one row each")
    upstream = np.ones(count, dtype=bool) if neighbour_upstream is None else np.asarray(neighbour_upstream)
    if leader_reference is None and upstream.shape != (count,):
        raise ValueError("a follower needs one upstream flag per neighbour, at least one of them set")
    rows = list(
        zip(
            map(tuple, pos.tolist()),
            map(tuple, vel.tolist()),
            map(tuple, acc.tolist()),
            map(tuple, offsets.tolist()),
            upstream.reshape(-1).tolist() if upstream.shape == (count,) else [True] * count,
            strict=True,
        )
    )
    leader = None
    if leader_reference is not None:
        leader = tuple(
            tuple(np.asarray(v, dtype=float).reshape(3).tolist())
            for v in (leader_reference.pos_enu_m, leader_reference.vel_enu_mps, leader_reference.acc_enu_mps2)
        )
    target = consensus_target(tuple(own.tolist()), rows, leader, leader_neighbour_weight)  # type: ignore[arg-type]
    return ReferenceSample(*(np.array(v) for v in target))
