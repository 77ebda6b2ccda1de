"""Vectorised clearance geometry between points or segments and the world's obstacles.

Used by the SITL's collision check (every physics step), the planner (is this leg clear?) and the
metrics (minimum clearance). Pure numpy; ENU metres; obstacles are the vertical prisms of
:mod:`protocols.world`.

Clearance is signed: positive outside an obstacle (the distance to its surface), negative inside
(minus the depth). For 3-D points an obstacle with a height is a prism from the ground to
``height_m``, so a point above it has the true 3-D distance to the prism's top or rim.

Build an :class:`ObstacleSet` once when the obstacles do not change (the SITL does): every
function accepts either that or a plain sequence of obstacle models.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from protocols.world import Circle, Obstacle, Polygon, Segment

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ObstacleSet:
    """Obstacles grouped by kind into arrays (K = circles + segments + polygons, in that order).

    Attributes:
        circle_center_m: (C, 2) centres.
        circle_radius_m: (C,) radii.
        segment_start_m: (S, 2) wall starts.
        segment_end_m: (S, 2) wall ends.
        segment_half_width_m: (S,) half of each wall's thickness.
        edge_start_m: (E, 2) start of every polygon edge, polygon after polygon.
        edge_end_m: (E, 2) end of every polygon edge.
        polygon_first_edge: (P,) index of each polygon's first edge in the edge arrays.
        height_m: (K,) obstacle heights, ``inf`` where unbounded.
    """

    circle_center_m: FloatArray
    circle_radius_m: FloatArray
    segment_start_m: FloatArray
    segment_end_m: FloatArray
    segment_half_width_m: FloatArray
    edge_start_m: FloatArray
    edge_end_m: FloatArray
    polygon_first_edge: NDArray[np.intp]
    height_m: FloatArray

    @classmethod
    def from_obstacles(cls, obstacles: Sequence[Obstacle] | ObstacleSet) -> ObstacleSet:
        """Group ``obstacles`` by kind (an ObstacleSet is returned as it is)."""
        if isinstance(obstacles, ObstacleSet):
            return obstacles
        circles = [o for o in obstacles if isinstance(o, Circle)]
        segments = [o for o in obstacles if isinstance(o, Segment)]
        polygons = [o for o in obstacles if isinstance(o, Polygon)]
        starts: list[tuple[float, float]] = []
        ends: list[tuple[float, float]] = []
        first_edge: list[int] = []
        for polygon in polygons:
            first_edge.append(len(starts))
            vertices = polygon.vertices_m
            starts.extend(vertices)
            ends.extend(vertices[1:] + vertices[:1])
        ordered = [*circles, *segments, *polygons]
        return cls(
            circle_center_m=np.array([c.center_m for c in circles], dtype=float).reshape(-1, 2),
            circle_radius_m=np.array([c.radius_m for c in circles], dtype=float),
            segment_start_m=np.array([s.start_m for s in segments], dtype=float).reshape(-1, 2),
            segment_end_m=np.array([s.end_m for s in segments], dtype=float).reshape(-1, 2),
            segment_half_width_m=np.array([s.thickness_m / 2.0 for s in segments], dtype=float),
            edge_start_m=np.array(starts, dtype=float).reshape(-1, 2),
            edge_end_m=np.array(ends, dtype=float).reshape(-1, 2),
            polygon_first_edge=np.array(first_edge, dtype=np.intp),
            height_m=np.array([np.inf if o.height_m is None else o.height_m for o in ordered], dtype=float),
        )

    @property
    def count(self) -> int:
        """The number of obstacles K."""
        return int(self.height_m.shape[0])


def _dot(u: FloatArray, v: FloatArray) -> FloatArray:
    """Dot products of 2- or 3-vectors (..., D), broadcast: x·x' + y·y' (+ z·z'), in that order.

    The metrics measure 3-D points against 3-D paths with the same point-segment distance the
    planner uses in 2-D.
    """
    total = u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]
    for axis in range(2, u.shape[-1]):
        total = total + u[..., axis] * v[..., axis]
    return total


def lengths(vectors: FloatArray) -> FloatArray:
    """Euclidean length of each 2-vector (..., 2): shape (...).

    The same value as ``np.linalg.norm(vectors, axis=-1)``, bit for bit (the same products, sum
    and root), at a fraction of its cost on the small arrays the planner uses.
    """
    return np.sqrt(_dot(vectors, vectors))


def _point_segment(points: FloatArray, start: FloatArray, end: FloatArray) -> FloatArray:
    """Distance from points to segments, all (..., D) and broadcast together: shape (...)."""
    direction = end - start
    length_sq = _dot(direction, direction)
    safe_length_sq = np.where(length_sq > 0.0, length_sq, 1.0)  # a point-like segment: t = 0
    rel = points - start
    t = np.minimum(np.maximum(_dot(rel, direction) / safe_length_sq, 0.0), 1.0)
    closest = rel - t[..., None] * direction
    return np.sqrt(_dot(closest, closest))


def point_segment_distance(points: FloatArray, start: FloatArray, end: FloatArray) -> FloatArray:
    """Distance from each of M points (M, D) to each of S segments (S, D)-(S, D), D 2 or 3: (M, S)."""
    return _point_segment(points[:, None, :], start[None, :, :], end[None, :, :])


def point_segment_distance_pairs(points: FloatArray, start: FloatArray, end: FloatArray) -> FloatArray:
    """Distance from point k (P, 2) to segment k (P, 2)-(P, 2), for each k: shape (P,).

    The same arithmetic as :func:`point_segment_distance` (bit for bit), on chosen pairs only.
    """
    return _point_segment(points, start, end)


def _cross(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray) -> FloatArray:
    return ax * by - ay * bx


def _intersect(a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray) -> NDArray[np.bool_]:
    """Proper crossings of segments a0-a1 and b0-b1, all (..., 2) and broadcast together."""
    da = a1 - a0
    db = b1 - b0
    ab = b0 - a0
    ab1 = b1 - a0
    o1 = _cross(da[..., 0], da[..., 1], ab[..., 0], ab[..., 1])
    o2 = _cross(da[..., 0], da[..., 1], ab1[..., 0], ab1[..., 1])
    ba = a0 - b0
    ba1 = a1 - b0
    o3 = _cross(db[..., 0], db[..., 1], ba[..., 0], ba[..., 1])
    o4 = _cross(db[..., 0], db[..., 1], ba1[..., 0], ba1[..., 1])
    return (o1 * o2 < 0.0) & (o3 * o4 < 0.0)


def segments_intersect(a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray) -> NDArray[np.bool_]:
    """Whether each of M segments a0-a1 (M, 2) crosses each of S segments b0-b1 (S, 2): (M, S).

    Proper crossings only; touching and collinear overlaps show up as a zero distance in
    :func:`segment_segment_distance` instead.
    """
    return _intersect(a0[:, None, :], a1[:, None, :], b0[None, :, :], b1[None, :, :])


def _segment_segment(a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray) -> FloatArray:
    """Least distance between segments a0-a1 and b0-b1, all (..., 2) and broadcast together."""
    distance = np.minimum(
        np.minimum(_point_segment(a0, b0, b1), _point_segment(a1, b0, b1)),
        np.minimum(_point_segment(b0, a0, a1), _point_segment(b1, a0, a1)),
    )
    return np.where(_intersect(a0, a1, b0, b1), 0.0, distance)


def segment_segment_distance(a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray) -> FloatArray:
    """Least distance between each of M segments (M, 2)-(M, 2) and each of S segments: (M, S)."""
    return _segment_segment(a0[:, None, :], a1[:, None, :], b0[None, :, :], b1[None, :, :])


def segment_segment_distance_pairs(
    a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray
) -> FloatArray:
    """Least distance between segment k of a (P, 2)-(P, 2) and segment k of b, for each k: (P,).

    The same arithmetic as :func:`segment_segment_distance` (bit for bit), on chosen pairs only.
    """
    return _segment_segment(a0, a1, b0, b1)


def points_in_polygons(points: FloatArray, obstacles: ObstacleSet) -> NDArray[np.bool_]:
    """Whether each of M points (M, 2) lies inside each polygon (crossing-number rule): (M, P)."""
    start, end = obstacles.edge_start_m, obstacles.edge_end_m
    px, py = points[:, 0:1], points[:, 1:2]
    straddles = (start[None, :, 1] > py) != (end[None, :, 1] > py)
    dy = end[:, 1] - start[:, 1]
    safe_dy = np.where(dy == 0.0, 1.0, dy)
    x_cross = start[None, :, 0] + (py - start[None, :, 1]) * (end[:, 0] - start[:, 0]) / safe_dy
    crossings = (straddles & (px < x_cross)).astype(np.int64)
    return (np.add.reduceat(crossings, obstacles.polygon_first_edge, axis=1) % 2) == 1


def _footprint_clearance(points_xy: FloatArray, obstacles: ObstacleSet) -> FloatArray:
    """Signed horizontal clearance of M points to every obstacle's footprint: (M, K)."""
    parts = []
    if obstacles.circle_radius_m.size:
        offset = points_xy[:, None, :] - obstacles.circle_center_m[None, :, :]
        parts.append(np.sqrt(np.einsum("mck,mck->mc", offset, offset)) - obstacles.circle_radius_m)
    if obstacles.segment_half_width_m.size:
        parts.append(
            point_segment_distance(points_xy, obstacles.segment_start_m, obstacles.segment_end_m)
            - obstacles.segment_half_width_m
        )
    if obstacles.polygon_first_edge.size:
        edge_distance = point_segment_distance(points_xy, obstacles.edge_start_m, obstacles.edge_end_m)
        distance = np.minimum.reduceat(edge_distance, obstacles.polygon_first_edge, axis=1)
        parts.append(np.where(points_in_polygons(points_xy, obstacles), -distance, distance))
    if not parts:
        return np.empty((points_xy.shape[0], 0))
    return np.concatenate(parts, axis=1)


def obstacle_clearance(points: ArrayLike, obstacles: Sequence[Obstacle] | ObstacleSet) -> FloatArray:
    """Signed clearance in metres of each point to each obstacle: shape (M, K).

    Args:
        points: (M, 2) horizontal points, or (M, 3) ENU points (z up; obstacles with a height are
            then prisms from the ground to that height).
        obstacles: the obstacles, in the order of :class:`ObstacleSet` (circles, segments, polygons)
            when a set is given, else circles, segments and polygons of the sequence in turn.
    """
    group = ObstacleSet.from_obstacles(obstacles)
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    footprint = _footprint_clearance(pts[:, :2], group)
    if pts.shape[1] < 3 or not np.isfinite(group.height_m).any():
        return footprint
    above = pts[:, 2:3] - group.height_m[None, :]
    over_top = np.sqrt(np.maximum(footprint, 0.0) ** 2 + np.maximum(above, 0.0) ** 2)
    inside = np.maximum(footprint, above)
    return np.where(above > 0.0, over_top, np.where(footprint < 0.0, inside, footprint))


def distance_to_obstacles(points: ArrayLike, obstacles: Sequence[Obstacle] | ObstacleSet) -> FloatArray:
    """Signed clearance in metres of each point (M, 2 or 3) to the nearest obstacle: shape (M,).

    ``inf`` where there are no obstacles.
    """
    clearance = obstacle_clearance(points, obstacles)
    if clearance.shape[1] == 0:
        return np.full(clearance.shape[0], np.inf)
    return clearance.min(axis=1)


def segments_clearance(
    starts: ArrayLike,
    ends: ArrayLike,
    obstacles: Sequence[Obstacle] | ObstacleSet,
    altitude_m: float | None = None,
) -> FloatArray:
    """Least clearance in metres between each of M horizontal segments and any obstacle: (M,).

    Exact for circles and walls (negative when the segment enters them: minus the greatest depth
    along it). For polygons the value is the distance to the boundary when outside and at most 0
    when the segment crosses or enters the polygon.

    Args:
        starts: (M, 2) or (M, 3) segment starts (only x, y are used).
        ends: (M, 2) or (M, 3) segment ends.
        obstacles: the obstacles.
        altitude_m: when given, obstacles whose top is at or below this altitude are ignored
            (the segment passes over them).
    """
    group = ObstacleSet.from_obstacles(obstacles)
    a0 = np.atleast_2d(np.asarray(starts, dtype=float))[:, :2]
    a1 = np.atleast_2d(np.asarray(ends, dtype=float))[:, :2]
    parts = []
    if group.circle_radius_m.size:
        centres = group.circle_center_m
        parts.append(point_segment_distance(centres, a0, a1).T - group.circle_radius_m)
    if group.segment_half_width_m.size:
        parts.append(
            segment_segment_distance(a0, a1, group.segment_start_m, group.segment_end_m)
            - group.segment_half_width_m
        )
    if group.polygon_first_edge.size:
        edge_distance = segment_segment_distance(a0, a1, group.edge_start_m, group.edge_end_m)
        distance = np.minimum.reduceat(edge_distance, group.polygon_first_edge, axis=1)
        inside = points_in_polygons(a0, group) | points_in_polygons(a1, group)
        parts.append(np.where(inside, np.minimum(-distance, 0.0), distance))
    if not parts:
        return np.full(a0.shape[0], np.inf)
    clearance = np.concatenate(parts, axis=1)
    if altitude_m is not None:
        clearance = np.where(group.height_m[None, :] <= altitude_m, np.inf, clearance)
    return clearance.min(axis=1)


def segment_clear(
    a: ArrayLike,
    b: ArrayLike,
    obstacles: Sequence[Obstacle] | ObstacleSet,
    margin: float = 0.0,
    altitude_m: float | None = None,
) -> bool:
    """Whether the segment a-b, swept with radius ``margin`` metres, stays clear of every obstacle.

    Args:
        a: start ``(x, y)`` or ``(x, y, z)`` in metres, ENU.
        b: end, likewise.
        obstacles: the obstacles.
        margin: the sweep radius (vehicle radius plus safety margin), metres, >= 0.
        altitude_m: see :func:`segments_clearance`.
    """
    clearance = segments_clearance(
        np.asarray(a, dtype=float)[None, :], np.asarray(b, dtype=float)[None, :], obstacles, altitude_m
    )
    return bool(clearance[0] > margin)
