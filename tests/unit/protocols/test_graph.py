"""Topology maths: Laplacian, pinning, interaction matrix and the leader-path check."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols import graph


def reachable_from_leaders(n: int, edges: list[graph.Edge], leaders: set[int]) -> set[int]:
    """Test oracle: vehicles reached from a leader by breadth-first search."""
    adjacent: dict[int, set[int]] = {i: set() for i in range(n)}
    for a, b in edges:
        adjacent[a].add(b)
        adjacent[b].add(a)
    seen, frontier = set(leaders), list(leaders)
    while frontier:
        for other in adjacent[frontier.pop()]:
            if other not in seen:
                seen.add(other)
                frontier.append(other)
    return seen


@st.composite
def connected_graphs(draw: st.DrawFn, max_n: int = 12) -> tuple[int, list[graph.Edge]]:
    """A random connected graph: a random spanning tree plus random extra edges."""
    n = draw(st.integers(min_value=1, max_value=max_n))
    edges = {(draw(st.integers(0, i - 1)), i) for i in range(1, n)}
    if n > 1:
        extra = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=2 * n))
        edges |= {(min(a, b), max(a, b)) for a, b in extra if a != b}
    return n, sorted(edges)


def test_laplacian_of_a_path() -> None:
    expected = np.array([[1, -1, 0], [-1, 2, -1], [0, -1, 1]], dtype=float)
    np.testing.assert_array_equal(graph.laplacian(3, [(0, 1), (2, 1), (1, 0)]), expected)


def test_pinning_marks_leaders_only() -> None:
    np.testing.assert_array_equal(graph.pinning(3, [2]), np.diag([0.0, 0.0, 1.0]))


def test_interaction_matrix_rows_are_the_consensus_average() -> None:
    # Leader 0 sees the reference and vehicle 1; follower 1 sees 0 and 2; follower 2 sees 1.
    matrix = graph.interaction_matrix(3, [(0, 1), (1, 2)], [0])
    expected = np.array([[1.0, -0.5, 0.0], [-0.5, 1.0, -0.5], [0.0, -1.0, 1.0]])
    np.testing.assert_allclose(matrix, expected)


def test_interaction_matrix_refuses_an_isolated_follower() -> None:
    with pytest.raises(ValueError, match=r"followers \[2\]"):
        graph.interaction_matrix(3, [(0, 1)], [0])


@pytest.mark.parametrize(
    ("edge", "match"), [((0, 3), "outside"), ((1, 1), "self-loop"), ((-1, 0), "outside")]
)
def test_bad_edges_are_rejected(edge: graph.Edge, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        graph.laplacian(3, [edge])


@pytest.mark.parametrize(
    ("edges", "n", "lambda2"),
    [
        (graph.complete_edges(4), 4, 4.0),  # K_n: λ2 = n
        (graph.ring_edges(4), 4, 2.0),  # C_4: 2 − 2 cos(2π/4)
        ([(0, 1), (1, 2)], 3, 1.0),  # P_3
    ],
)
def test_lambda2_of_known_graphs(edges: list[graph.Edge], n: int, lambda2: float) -> None:
    report = graph.check_leader_paths(n, edges, [0])
    assert report.lambda2 == pytest.approx(lambda2)
    assert report.ok
    assert report.min_eig > 0.0


def test_interaction_matrix_is_invertible_exactly_when_report_is_ok() -> None:
    edges = [(0, 1), (2, 3)]
    assert not graph.check_leader_paths(4, edges, [0]).ok
    assert np.linalg.matrix_rank(graph.interaction_matrix(4, edges, [0])) == 3
    assert graph.check_leader_paths(4, edges, [0, 2]).ok
    assert np.linalg.matrix_rank(graph.interaction_matrix(4, edges, [0, 2])) == 4


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(connected_graphs(), st.data())
def test_a_connected_graph_with_a_leader_passes(
    sample: tuple[int, list[graph.Edge]], data: st.DataObject
) -> None:
    n, edges = sample
    leaders = data.draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=n, unique=True))
    report = graph.check_leader_paths(n, edges, leaders)
    assert report.ok
    assert report.unreachable == ()
    assert report.min_eig > 0.0
    assert (report.lambda2 > 0.0) == (n > 1)
    assert np.linalg.matrix_rank(graph.interaction_matrix(n, edges, leaders)) == n


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(connected_graphs(max_n=8), connected_graphs(max_n=8), st.data())
def test_a_component_without_its_leader_fails_and_is_named(
    first: tuple[int, list[graph.Edge]], second: tuple[int, list[graph.Edge]], data: st.DataObject
) -> None:
    # Two components side by side; the second loses its leader.
    n1, edges1 = first
    n2, edges2 = second
    n = n1 + n2
    edges = edges1 + [(a + n1, b + n1) for a, b in edges2]
    leader = data.draw(st.integers(0, n1 - 1))
    assert graph.check_leader_paths(n, edges, [leader, n1]).ok
    report = graph.check_leader_paths(n, edges, [leader])
    assert not report.ok
    assert report.unreachable == tuple(range(n1, n))
    assert report.min_eig == pytest.approx(0.0, abs=1e-9)
    assert report.lambda2 == 0.0


@settings(max_examples=80, deadline=None, derandomize=True, database=None)
@given(st.integers(1, 9), st.data())
def test_unreachable_matches_a_graph_search(n: int, data: st.DataObject) -> None:
    pairs = data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=2 * n))
    edges = [(a, b) for a, b in pairs if a != b]
    leaders = set(data.draw(st.lists(st.integers(0, n - 1), max_size=3)))
    report = graph.check_leader_paths(n, edges, leaders)
    expected = sorted(set(range(n)) - reachable_from_leaders(n, edges, leaders))
    assert list(report.unreachable) == expected


def test_generators() -> None:
    assert graph.complete_edges(3) == [(0, 1), (0, 2), (1, 2)]
    assert graph.ring_edges(1) == []
    assert graph.ring_edges(2) == [(0, 1)]
    assert graph.ring_edges(3) == [(0, 1), (0, 2), (1, 2)]
    points = [[0.0, 0.0], [1.0, 0.0], [5.0, 0.0], [6.0, 0.0]]
    assert graph.nearest_k_edges(points, 1) == [(0, 1), (2, 3)]
    assert graph.nearest_k_edges(points, 2) == [(0, 1), (0, 2), (1, 2), (1, 3), (2, 3)]
    with pytest.raises(ValueError, match="at least 1"):
        graph.nearest_k_edges(points, 0)
