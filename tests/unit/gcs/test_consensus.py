"""The consensus reference of Eq. 8: exact at consensus, translation invariant, convergent."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.consensus import consensus_reference, leader_hops
from gcs.core.reference import ReferenceSample

coord = st.floats(-50.0, 50.0, allow_nan=False)
vec3 = st.tuples(coord, coord, coord).map(np.array)


@st.composite
def swarms(draw: st.DrawFn) -> tuple[int, list[tuple[int, int]], list[int], np.ndarray, ReferenceSample]:
    """A connected undirected graph of 2..8 vehicles with 1..2 leaders, offsets and a reference."""
    n = draw(st.integers(2, 8))
    edges = []
    for i in range(1, n):  # a random spanning tree keeps the graph connected
        edges.append((draw(st.integers(0, i - 1)), i))
    extra = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=6))
    edges += [(a, b) for a, b in extra if a != b and (a, b) not in edges and (b, a) not in edges]
    leaders = draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=2, unique=True))
    offsets = np.array([draw(vec3) for _ in range(n)])
    reference = ReferenceSample(draw(vec3), draw(vec3), draw(vec3))
    return n, edges, leaders, offsets, reference


def _neighbours(n: int, edges: list[tuple[int, int]]) -> list[list[int]]:
    table: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges:
        table[a].append(b)
        table[b].append(a)
    return table


def _references(
    swarm: tuple, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, weight: float = 1.0
) -> list[ReferenceSample]:
    n, edges, leaders, offsets, reference = swarm
    table = _neighbours(n, edges)
    hops = leader_hops(n, edges, leaders)
    return [
        consensus_reference(
            offsets[i],
            pos[table[i]],
            vel[table[i]],
            acc[table[i]],
            offsets[table[i]],
            neighbour_upstream=hops[table[i]] < hops[i],
            leader_reference=reference if i in leaders else None,
            leader_neighbour_weight=weight,
        )
        for i in range(n)
    ]


@settings(deadline=None)
@given(swarm=swarms(), weight=st.floats(0.0, 1.0))
def test_reference_is_the_slot_at_consensus(swarm, weight: float) -> None:
    n, _, _, offsets, reference = swarm
    pos = reference.pos_enu_m + offsets
    vel = np.tile(reference.vel_enu_mps, (n, 1))
    acc = np.tile(reference.acc_enu_mps2, (n, 1))
    for i, target in enumerate(_references(swarm, pos, vel, acc, weight)):
        np.testing.assert_allclose(target.pos_enu_m, reference.pos_enu_m + offsets[i], atol=1e-9)
        np.testing.assert_allclose(target.vel_enu_mps, reference.vel_enu_mps, atol=1e-9)
        np.testing.assert_allclose(target.acc_enu_mps2, reference.acc_enu_mps2, atol=1e-9)


@settings(deadline=None)
@given(swarm=swarms(), shift=vec3, seed=st.integers(0, 2**32 - 1))
def test_formation_error_is_invariant_under_translation(swarm, shift: np.ndarray, seed: int) -> None:
    n, edges, leaders, offsets, reference = swarm
    rng = np.random.default_rng(seed)
    pos, vel, acc = rng.normal(size=(3, n, 3)) * 5.0
    moved_ref = ReferenceSample(reference.pos_enu_m + shift, reference.vel_enu_mps, reference.acc_enu_mps2)
    before = _references(swarm, pos, vel, acc)
    after = _references((n, edges, leaders, offsets, moved_ref), pos + shift, vel, acc)
    for i in range(n):
        np.testing.assert_allclose(
            after[i].pos_enu_m - (pos[i] + shift), before[i].pos_enu_m - pos[i], atol=1e-9
        )


@settings(max_examples=30, deadline=None)
@given(swarm=swarms(), seed=st.integers(0, 2**32 - 1))
def test_agreement_iteration_converges_to_the_slots(swarm, seed: int) -> None:
    """Each vehicle repeatedly moving to its x̄ᵈ (Jacobi iteration of Eq. 9) ends in formation.

    This converges only because G̃ is invertible (every vehicle reaches a leader): a wrong
    normalisation or a sign error in dᵢⱼ would make it stall away from the slots or diverge.
    """
    n, _, _, offsets, reference = swarm
    pos = np.random.default_rng(seed).normal(size=(n, 3)) * 20.0
    zero = np.zeros((n, 3))
    for _ in range(4000):
        targets = _references(swarm, pos, zero, zero)
        new = 0.5 * pos + 0.5 * np.array([t.pos_enu_m for t in targets])  # lazy: avoids bipartite 2-cycles
        if np.max(np.abs(new - pos)) < 1e-10:
            break
        pos = new
    np.testing.assert_allclose(pos, reference.pos_enu_m + offsets, atol=1e-6)


def test_leader_weight_zero_tracks_its_reference_alone() -> None:
    reference = ReferenceSample(np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, 0.0]), np.zeros(3))
    target = consensus_reference(
        [0.0, 0.0, 0.0],
        [[9.0, 9.0, 9.0]],
        [[1.0, 1.0, 1.0]],
        [[1.0, 1.0, 1.0]],
        [[-2.0, -2.0, 0.0]],
        leader_reference=reference,
        leader_neighbour_weight=0.0,
    )
    np.testing.assert_allclose(target.pos_enu_m, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(target.vel_enu_mps, [0.5, 0.0, 0.0])


def test_leader_form_of_eq8_with_full_weight() -> None:
    reference = ReferenceSample(np.zeros(3), np.zeros(3), np.zeros(3))
    # One follower with offset (-2, 0, 0) sits at (-1, 0, 0): it implies the leader at (1, 0, 0).
    target = consensus_reference(
        [0.0, 0.0, 0.0],
        [[-1.0, 0.0, 0.0]],
        [[0.0] * 3],
        [[0.0] * 3],
        [[-2.0, 0.0, 0.0]],
        leader_reference=reference,
    )
    np.testing.assert_allclose(target.pos_enu_m, [0.5, 0.0, 0.0])


def test_follower_without_neighbours_is_refused() -> None:
    empty = np.zeros((0, 3))
    with pytest.raises(ValueError, match="at least one neighbour"):
        consensus_reference([1.0, 0.0, 0.0], empty, empty, empty, empty)


def test_mismatched_rows_are_refused() -> None:
    with pytest.raises(ValueError, match="one row each"):
        consensus_reference([0.0] * 3, [[0.0] * 3], [[0.0] * 3, [0.0] * 3], [[0.0] * 3], [[0.0] * 3])


def test_leader_feeds_forward_its_reference_acceleration_only() -> None:
    """Averaging the neighbours' commands (which follow the leader's) back into it would close a loop."""
    reference = ReferenceSample(np.zeros(3), np.zeros(3), np.array([0.1, -0.2, 0.3]))
    target = consensus_reference(
        [0.0] * 3,
        [[1.0, 0.0, 0.0]],
        [[0.5, 0.0, 0.0]],
        [[4.0, 4.0, 4.0]],
        [[0.0] * 3],
        leader_reference=reference,
    )
    np.testing.assert_allclose(target.acc_enu_mps2, [0.1, -0.2, 0.3])
    np.testing.assert_allclose(target.vel_enu_mps, [0.25, 0.0, 0.0])


@given(swarm=swarms())
def test_every_follower_has_an_upstream_neighbour_and_the_feed_forward_graph_is_acyclic(swarm) -> None:
    n, edges, leaders, _, _ = swarm
    hops = leader_hops(n, edges, leaders)
    table = _neighbours(n, edges)
    assert np.all(hops[leaders] == 0)
    for i in set(range(n)) - set(leaders):
        assert hops[i] > 0
        assert any(hops[j] == hops[i] - 1 for j in table[i])  # upstream means strictly fewer hops


def test_leader_hops_marks_vehicles_without_a_path() -> None:
    np.testing.assert_array_equal(leader_hops(4, [(0, 1), (2, 3)], [0]), [0, 1, -1, -1])


def test_follower_feeds_forward_upstream_accelerations_only() -> None:
    target = consensus_reference(
        [0.0] * 3,
        [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        [[0.0] * 3, [0.0] * 3],
        [[2.0, 0.0, 0.0], [-6.0, 0.0, 0.0]],
        [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        neighbour_upstream=[True, False],
    )
    np.testing.assert_allclose(target.acc_enu_mps2, [2.0, 0.0, 0.0])
    plain = consensus_reference(
        [0.0] * 3,
        [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        [[0.0] * 3, [0.0] * 3],
        [[2.0, 0.0, 0.0], [-6.0, 0.0, 0.0]],
        [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
    )
    np.testing.assert_allclose(plain.acc_enu_mps2, [-2.0, 0.0, 0.0])
