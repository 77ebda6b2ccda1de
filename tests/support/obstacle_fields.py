"""Seeded random obstacle fields of circles and walls: the one generator the tests and benchmarks share.

Every random field of the planner's property tests, the generality scenario and the planner
benchmark comes from :func:`random_obstacles`, so a field is defined by its seed and its
parameters alone, and a change to the draw order shows up everywhere at once.

Draw order, per attempt (fixed: seeds stay meaningful): x, y, the kind (circle with probability
``circle_share``), then the circle's radius, or the wall's angle and half-length. An attempt that
comes too close to a keep-clear set is discarded and the next one drawn. ENU metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from protocols.geometry import distance_to_obstacles
from protocols.world import Circle, Obstacle, Segment


@dataclass(frozen=True)
class KeepClear:
    """Points (M, 2) that every obstacle must keep at least ``distance_m`` from (its surface), metres."""

    points_m: ArrayLike
    distance_m: float


def random_obstacles(
    rng: np.random.Generator,
    count: int,
    *,
    x_m: tuple[float, float],
    y_m: tuple[float, float],
    circle_share: float,
    radius_m: tuple[float, float],
    half_length_m: tuple[float, float],
    thickness_m: float,
    keep_clear: Sequence[KeepClear] = (),
) -> list[Obstacle]:
    """``count`` circles and walls placed uniformly in a box, each keeping clear of ``keep_clear``.

    Args:
        rng: the random stream (drawn from in the order of the module docstring).
        count: how many obstacles to return.
        x_m: (low, high) of the centres' x, ENU metres.
        y_m: (low, high) of the centres' y.
        circle_share: probability that an obstacle is a circle (else a wall).
        radius_m: (low, high) of a circle's radius.
        half_length_m: (low, high) of half a wall's length (its angle is uniform in [0, π)).
        thickness_m: every wall's thickness.
        keep_clear: point sets and the least distance every obstacle keeps from each.

    Returns:
        The obstacles, in the order drawn.
    """
    clear_of = [(np.asarray(k.points_m, dtype=float).reshape(-1, 2), k.distance_m) for k in keep_clear]
    obstacles: list[Obstacle] = []
    while len(obstacles) < count:
        x, y = rng.uniform(x_m[0], x_m[1]), rng.uniform(y_m[0], y_m[1])
        candidate: Obstacle
        if rng.random() < circle_share:
            candidate = Circle(center_m=(x, y), radius_m=float(rng.uniform(*radius_m)))
        else:
            angle, half = rng.uniform(0.0, np.pi), rng.uniform(*half_length_m)
            d = half * np.array([np.cos(angle), np.sin(angle)])
            candidate = Segment(
                start_m=(x - d[0], y - d[1]), end_m=(x + d[0], y + d[1]), thickness_m=thickness_m
            )
        if all(distance_to_obstacles(points, [candidate]).min() >= distance for points, distance in clear_of):
            obstacles.append(candidate)
    return obstacles
