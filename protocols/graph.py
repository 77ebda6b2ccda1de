"""Topology maths for the consensus of paper Eq. 6–10: Laplacian, pinning, interaction matrix.

The swarm's neighbour graph is undirected and unweighted (a_ij = 1 when i and j exchange
states). Vehicles are numbered 0..n−1 here; callers map their system ids to indices. The
consensus reference of DESIGN.md uses the normalised interaction matrix
``G̃ = (G^D + G^L)⁻¹ (L + G^L)`` with ``L = G^D − A`` the Laplacian, ``G^D`` the degree matrix
and ``G^L`` the pinning matrix (1 on the diagonal of every leader, which also sees the
reference). ``G̃`` is invertible exactly when ``L + G^L`` is, i.e. when every connected component
holds a leader: every vehicle has a path to some leader. :func:`check_leader_paths` checks this
numerically (the null space of ``L + G^L`` is spanned by the indicator vectors of the components
without a leader, which names the vehicles that cannot be reached) and reports ``λ2(L)``, the
algebraic connectivity that sets the slowest consensus rate. The GCS and the planner call it on
every topology before using it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
Edge = tuple[int, int]

# Eigenvalues below this (relative to the largest possible, 2n for a unit-weight graph with
# pinning) are taken as zero: far below any non-zero eigenvalue of a graph of a few thousand
# vehicles, far above the rounding of a symmetric eigensolver.
_RELATIVE_ZERO = 1e-9


@dataclass(frozen=True)
class TopologyReport:
    """What a topology is worth for the consensus, as :func:`check_leader_paths` measured it.

    Attributes:
        lambda2: second-smallest eigenvalue of the Laplacian L (algebraic connectivity; 0 when the
            graph is disconnected, and 0 for a single vehicle).
        min_eig: smallest eigenvalue of L + G^L; positive exactly when every vehicle has a path
            to some leader.
        unreachable: indices (0-based, ascending) of vehicles with no path to any leader.
    """

    lambda2: float
    min_eig: float
    unreachable: tuple[int, ...]

    @property
    def ok(self) -> bool:
        """True when the interaction matrix is invertible: every vehicle reaches a leader."""
        return not self.unreachable


def _check_edges(n: int, edges: Iterable[Edge]) -> list[Edge]:
    checked = []
    for i, j in edges:
        if not (0 <= i < n and 0 <= j < n):
            raise ValueError(f"edge ({i}, {j}) names a vehicle outside 0..{n - 1}")
        if i == j:
            raise ValueError(f"edge ({i}, {j}) is a self-loop")
        checked.append((int(i), int(j)))
    return checked


def adjacency(n: int, edges: Iterable[Edge]) -> FloatArray:
    """Symmetric 0/1 adjacency matrix A (n×n) of the undirected graph; repeated edges count once.

    Raises:
        ValueError: an edge names an index outside 0..n−1 or joins a vehicle to itself.
    """
    matrix = np.zeros((n, n))
    for i, j in _check_edges(n, edges):
        matrix[i, j] = matrix[j, i] = 1.0
    return matrix


def laplacian(n: int, edges: Iterable[Edge]) -> FloatArray:
    """Graph Laplacian ``L = G^D − A`` (n×n), symmetric positive semi-definite."""
    matrix = adjacency(n, edges)
    return np.diag(matrix.sum(axis=1)) - matrix


def pinning(n: int, leaders: Iterable[int]) -> FloatArray:
    """Pinning matrix ``G^L`` (n×n): 1 on the diagonal of every leader, which sees the reference."""
    diagonal = np.zeros(n)
    for leader in leaders:
        if not 0 <= leader < n:
            raise ValueError(f"leader {leader} is outside 0..{n - 1}")
        diagonal[leader] = 1.0
    return np.diag(diagonal)


def interaction_matrix(n: int, edges: Iterable[Edge], leaders: Iterable[int]) -> FloatArray:
    """Normalised interaction matrix ``G̃ = (G^D + G^L)⁻¹ (L + G^L)`` of paper Eq. 8–10.

    Row i averages vehicle i's neighbours (and, for a leader, the reference), which is the
    consensus reference of DESIGN.md written as a matrix.

    Raises:
        ValueError: a follower has no neighbour at all, so its row cannot be normalised.
    """
    edge_list = list(edges)
    lap = laplacian(n, edge_list)
    pin = pinning(n, leaders)
    normaliser = np.diag(lap) + np.diag(pin)
    isolated = np.flatnonzero(normaliser == 0.0)
    if isolated.size:
        raise ValueError(f"followers {isolated.tolist()} have no neighbour and no reference")
    return (lap + pin) / normaliser[:, None]


def check_leader_paths(n: int, edges: Iterable[Edge], leaders: Iterable[int]) -> TopologyReport:
    """Check numerically that every vehicle has a path to a leader, and measure the topology.

    Args:
        n: number of vehicles (indices 0..n−1).
        edges: undirected edges (i, j); order and repetition do not matter.
        leaders: indices of the vehicles that see the reference.

    Returns:
        The report; ``report.ok`` is False when some vehicle cannot reach a leader, and
        ``report.unreachable`` lists them.
    """
    edge_list = list(edges)
    lap = laplacian(n, edge_list)
    pinned = lap + pinning(n, leaders)
    if n == 0:
        return TopologyReport(lambda2=0.0, min_eig=0.0, unreachable=())
    zero = _RELATIVE_ZERO * 2.0 * n
    lap_eigs = np.linalg.eigvalsh(lap)
    pinned_eigs, pinned_vectors = np.linalg.eigh(pinned)
    null_space = pinned_vectors[:, pinned_eigs < zero]
    weight = np.sum(null_space**2, axis=1)
    unreachable = tuple(int(i) for i in np.flatnonzero(weight > zero))
    lambda2 = float(lap_eigs[1]) if n > 1 else 0.0
    return TopologyReport(
        lambda2=lambda2 if lambda2 > zero else 0.0,
        min_eig=float(pinned_eigs[0]),
        unreachable=unreachable,
    )


def complete_edges(n: int) -> list[Edge]:
    """Every pair of vehicles are neighbours."""
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def ring_edges(n: int) -> list[Edge]:
    """Vehicle i neighbours i+1, and the last closes the ring to the first (one edge for n = 2).

    Edges come as (lower, higher) pairs, sorted, like every edge list of this module.
    """
    if n < 2:
        return []
    if n == 2:
        return [(0, 1)]
    return sorted((min(i, (i + 1) % n), max(i, (i + 1) % n)) for i in range(n))


def nearest_k_edges(points_m: ArrayLike, k: int) -> list[Edge]:
    """Undirected union of each vehicle's k nearest others (Euclidean; ties go to the lower index).

    Args:
        points_m: (n, d) positions, e.g. the formation offsets, in metres.
        k: neighbours per vehicle, at least 1; clipped to n − 1.
    """
    points = np.asarray(points_m, dtype=float)
    n = points.shape[0]
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    distances = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    np.fill_diagonal(distances, np.inf)
    edges: set[Edge] = set()
    for i in range(n):
        for j in np.argsort(distances[i], kind="stable")[: min(k, n - 1)]:
            edges.add((min(i, int(j)), max(i, int(j))))
    return sorted(edges)
