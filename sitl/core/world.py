"""Collision detection for the SITL: vehicles against the world's obstacles and against each other.

A vehicle is a sphere of radius r (``VehicleParams.radius_m``). It touches an obstacle when its
signed clearance to it (3-D, so flying over a low obstacle is fine) is below r, and another
vehicle when their centres are closer than 2r. Vehicles both resting on the ground (e.g. placed
close together before takeoff) do not count.

The pair check runs every physics step, so it keeps a Verlet list: all pairs closer than
2r + ``VERLET_SKIN_M`` when it was built (a distance matrix up to ``PAIR_MATRIX_MAX`` vehicles, a
k-d tree from scipy beyond). A pair outside the list was at least 2r + skin apart, so it cannot
touch before some vehicle has moved half the skin; until then each step only measures the listed
pairs (usually none in a formation metres apart), and the list is rebuilt as soon as any vehicle
has moved that far. Exact, and for N = 1000 a few array operations per step. The obstacle check
does the same with each vehicle's free distance (see :meth:`CollisionChecker.obstacle_contacts`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from protocols.geometry import ObstacleSet, distance_to_obstacles
from protocols.world import World

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
PairArray = NDArray[np.intp]

PAIR_MATRIX_MAX = 64
VERLET_SKIN_M = 1.0


@dataclass(frozen=True)
class CrashGuard:
    """What the checker's caches promise: until one of these trips, a check finds nothing new.

    The compiled physics (:mod:`sitl.core.kernel`) runs several steps between two checks and
    stops after the first step at which a check could report a crash or would refresh a cache:
    a hard landing of a vehicle not yet crashed, a vehicle that moved as far as its free distance
    to the obstacles, one that moved half the Verlet skin, or a listed pair closer than 2r with
    one of the two airborne. Empty arrays switch a part off.

    Attributes:
        crashed: (N,) vehicles already crashed (their hard landings are not news).
        obstacle_at: (3, N) positions of the last exact obstacle check.
        obstacle_free_sq: (N,) squared free distances then: moving this far needs a new check.
        pairs_at: (3, N) positions the vehicle pair list was built at.
        half_skin_sq: squared half Verlet skin: moving this far needs a new list.
        candidates: (P, 2) listed pairs.
        contact_sq: squared contact distance (2r)².
    """

    crashed: BoolArray
    obstacle_at: FloatArray
    obstacle_free_sq: FloatArray
    pairs_at: FloatArray
    half_skin_sq: float
    candidates: NDArray[np.intp]
    contact_sq: float


def close_pairs(pos_enu_m: FloatArray, limit_m: float) -> PairArray:
    """(P, 2) index pairs ``i < j`` of the (3, N) positions closer than ``limit_m``, sorted by row."""
    count = pos_enu_m.shape[1]
    if count <= PAIR_MATRIX_MAX:
        offset = pos_enu_m[:, :, None] - pos_enu_m[:, None, :]
        close = np.einsum("kij,kij->ij", offset, offset) < limit_m * limit_m
        return np.argwhere(np.triu(close, k=1))
    pairs = cKDTree(pos_enu_m.T).query_pairs(limit_m, output_type="ndarray").astype(np.intp)
    pairs = np.sort(pairs.reshape(-1, 2), axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


class CollisionChecker:
    """Finds contacts for N vehicles of one radius in one world (keeps the pair list between steps)."""

    def __init__(self, world: World, radius_m: float) -> None:
        """Group the world's obstacles once; ``radius_m`` is the vehicles' collision radius."""
        self._obstacles = ObstacleSet.from_obstacles(world.obstacles)
        self._limit_m = 2.0 * radius_m
        self._radius_m = radius_m
        self._built_at: FloatArray | None = None
        self._candidates: PairArray = np.empty((0, 2), dtype=np.intp)
        self._checked_at: FloatArray | None = None
        self._free_sq: FloatArray = np.empty(0)
        self._guard: CrashGuard | None = None

    @property
    def has_obstacles(self) -> bool:
        """False in an empty world (the obstacle check can then be skipped)."""
        return self._obstacles.count > 0

    def obstacle_contacts(self, pos_enu_m: FloatArray) -> BoolArray:
        """(N,) whether each vehicle at ``pos_enu_m`` (3, N) touches an obstacle.

        Signed clearance changes by at most the distance moved, so after an exact check no vehicle
        can touch before one has moved as far as its free distance (clearance − r) was; until then
        this costs three array operations instead of the clearance to every obstacle.
        """
        count = pos_enu_m.shape[1]
        if not self.has_obstacles:
            return np.zeros(count, dtype=bool)
        if self._checked_at is not None:
            moved = pos_enu_m - self._checked_at
            if not (np.einsum("kn,kn->n", moved, moved) >= self._free_sq).any():
                return np.zeros(count, dtype=bool)
        return self._recheck_obstacles(pos_enu_m) < self._radius_m

    def vehicle_contacts(self, pos_enu_m: FloatArray, airborne: BoolArray) -> PairArray:
        """(P, 2) index pairs ``i < j`` of vehicles closer than twice the radius.

        Args:
            pos_enu_m: (3, N) positions, m.
            airborne: (N,) flags; a pair counts when at least one of the two is airborne.
        """
        if pos_enu_m.shape[1] < 2:
            return np.empty((0, 2), dtype=np.intp)
        if self._built_at is None or self._moved_half_the_skin(pos_enu_m):
            self._rebuild_pairs(pos_enu_m)
        candidates = self._candidates
        if candidates.shape[0] == 0:
            return candidates
        offset = pos_enu_m[:, candidates[:, 0]] - pos_enu_m[:, candidates[:, 1]]
        pairs = candidates[np.einsum("kp,kp->p", offset, offset) < self._limit_m * self._limit_m]
        return pairs[airborne[pairs[:, 0]] | airborne[pairs[:, 1]]]

    def guard(self, pos_enu_m: FloatArray, crashed: BoolArray) -> CrashGuard:
        """The :class:`CrashGuard` of the caches, filling any cache not built yet at ``pos_enu_m``.

        A cache built now is as exact as one built at the last check (each check is exact
        whatever positions its caches were built at), so this never changes what a check finds.
        """
        count = pos_enu_m.shape[1]
        if self.has_obstacles and self._checked_at is None:
            self._recheck_obstacles(pos_enu_m)
        if count >= 2 and self._built_at is None:
            self._rebuild_pairs(pos_enu_m)
        if self._guard is None:
            empty = np.empty((3, 0))
            self._guard = CrashGuard(
                crashed=crashed,
                obstacle_at=empty if self._checked_at is None else self._checked_at,
                obstacle_free_sq=self._free_sq,
                pairs_at=empty if self._built_at is None else self._built_at,
                half_skin_sq=(0.5 * VERLET_SKIN_M) ** 2,
                candidates=np.ascontiguousarray(self._candidates, dtype=np.intp),
                contact_sq=self._limit_m * self._limit_m,
            )
        return self._guard

    def _recheck_obstacles(self, pos_enu_m: FloatArray) -> FloatArray:
        clearance = distance_to_obstacles(pos_enu_m.T, self._obstacles)
        self._checked_at = pos_enu_m.copy()
        self._free_sq = np.square(np.maximum(clearance - self._radius_m, 0.0))
        self._guard = None
        return clearance

    def _rebuild_pairs(self, pos_enu_m: FloatArray) -> None:
        self._candidates = close_pairs(pos_enu_m, self._limit_m + VERLET_SKIN_M)
        self._built_at = pos_enu_m.copy()
        self._guard = None

    def _moved_half_the_skin(self, pos_enu_m: FloatArray) -> bool:
        moved = pos_enu_m - self._built_at
        return bool(np.einsum("kn,kn->n", moved, moved).max() > (0.5 * VERLET_SKIN_M) ** 2)
