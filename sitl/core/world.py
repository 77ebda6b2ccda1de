"""Collision detection for the SITL: vehicles against the world's obstacles and against each other.

A vehicle is a sphere of radius r (``VehicleParams.radius_m``). It touches an obstacle when its
signed clearance to it (3-D, so flying over a low obstacle is fine) is below r, and another
vehicle when their centres are closer than 2r. The pair check is an O(N²) numpy distance matrix
up to ``PAIR_MATRIX_MAX`` vehicles and a k-d tree (scipy) beyond, so N = 1000 stays cheap.
Vehicles both resting on the ground (e.g. placed close together before takeoff) do not count.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from protocols.geometry import ObstacleSet, distance_to_obstacles
from protocols.world import World

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

PAIR_MATRIX_MAX = 256


class CollisionChecker:
    """Finds contacts for vehicles of one radius in one world."""

    def __init__(self, world: World, radius_m: float) -> None:
        """Group the world's obstacles once; ``radius_m`` is the vehicles' collision radius."""
        self._obstacles = ObstacleSet.from_obstacles(world.obstacles)
        self._radius_m = radius_m

    def obstacle_contacts(self, pos_enu_m: FloatArray) -> BoolArray:
        """(N,) whether each vehicle at ``pos_enu_m`` (3, N) touches an obstacle."""
        if self._obstacles.count == 0:
            return np.zeros(pos_enu_m.shape[1], dtype=bool)
        return distance_to_obstacles(pos_enu_m.T, self._obstacles) < self._radius_m

    def vehicle_contacts(self, pos_enu_m: FloatArray, airborne: BoolArray) -> NDArray[np.intp]:
        """(P, 2) index pairs ``i < j`` of vehicles closer than twice the radius.

        Args:
            pos_enu_m: (3, N) positions.
            airborne: (N,) flags; a pair counts when at least one of the two is airborne.
        """
        count = pos_enu_m.shape[1]
        limit = 2.0 * self._radius_m
        if count < 2 or not airborne.any():
            return np.empty((0, 2), dtype=np.intp)
        if count <= PAIR_MATRIX_MAX:
            offset = pos_enu_m[:, :, None] - pos_enu_m[:, None, :]
            distance_sq = np.einsum("kij,kij->ij", offset, offset)
            distance_sq.flat[:: count + 1] = np.inf
            close = distance_sq < limit * limit
            if not close.any():
                return np.empty((0, 2), dtype=np.intp)
            pairs = np.argwhere(np.triu(close, k=1))
        else:
            pairs = cKDTree(pos_enu_m.T).query_pairs(limit, output_type="ndarray").astype(np.intp)
            pairs.sort(axis=1)
        return pairs[airborne[pairs[:, 0]] | airborne[pairs[:, 1]]]
