"""Shortest collision-free path in the plane (SelectOptimalPath of the paper's Algorithm 1).

A visibility graph over the inflated obstacles, searched with A*. Each inflated disk (a circle, or
an end of a wall or polygon edge, grown by the required clearance) is replaced by the regular
polygon circumscribed about it, with vertices just outside; its corners are the graph's nodes.
The number of corners per disk is the least that keeps the extra distance of a corner within
``tolerance_m`` of the true inflated boundary, so the path found is at most that much wider than
the true shortest one around each obstacle, and never closer than the clearance.

The graph is never built whole: A* expands a node by testing sight lines only to the corners that
could lie on a shortest path (corners whose polygon lies on one side of the sight line) and that
would improve their tentative distance, all in one vectorised clearance query per expansion.

``smooth_corners`` then rounds every corner with a circular arc that is verified clear, so that a
vehicle can follow the path at cruise speed. ENU horizontal plane, metres throughout.
"""

from __future__ import annotations

import heapq

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.core.obstacle_field import PRUNE_SLACK_M, FloatArray, ObstacleField, distance_matrix
from protocols.geometry import lengths, point_segment_distance, segment_segment_distance_pairs

_MIN_SIDES = 8
_MAX_SIDES = 64
_OUTSIDE_M = 1e-3  # corners sit this far outside the circumscribed polygon's inscribed circle
_CLEAR_TOL_M = 1e-9
_NEAR_CHUNK = 32  # obstacles tried first in a visibility fan (see _nearest_first)


def sides_for_tolerance(radius_m: ArrayLike, tolerance_m: float) -> NDArray[np.int64]:
    """Least even number of sides whose circumscribed polygon stays within ``tolerance_m`` of each circle.

    Args:
        radius_m: circle radius, or an array of them, metres.
        tolerance_m: how far the polygon's corners may lie outside the circle, metres.

    Returns:
        The number of sides per radius (same shape), clipped to [8, 64].
    """
    radius = np.asarray(radius_m, dtype=float)
    positive = radius > 0.0
    safe = np.where(positive, radius, 1.0)
    # Below pi / 64 the count is clipped anyway; the floor keeps a huge circle from dividing by 0.
    half_angle = np.maximum(np.arccos(safe / (safe + tolerance_m)), np.pi / _MAX_SIDES)
    sides = np.ceil(np.pi / half_angle).astype(np.int64)
    sides += sides % 2
    return np.where(positive, np.clip(sides, _MIN_SIDES, _MAX_SIDES), _MIN_SIDES)


def _corner_nodes(
    field: ObstacleField, clearance_m: float, tolerance_m: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Corners of the circumscribed polygons of every inflated disk, with each corner's two neighbours.

    Disks are taken in the order circles, capsule starts, capsule ends, each polygon's corners
    together; polygons with the same number of sides are computed at once.

    Returns:
        (points, previous, following), each (K, 2): a corner and the adjacent corners of its polygon.
    """
    center = np.vstack([field.disk_center_m, field.capsule_a_m, field.capsule_b_m])
    radius = np.concatenate([field.disk_radius_m, field.capsule_radius_m, field.capsule_radius_m])
    direction = field.capsule_b_m - field.capsule_a_m
    cap_angle = np.arctan2(direction[:, 1], direction[:, 0]) + 0.5 * np.pi
    phase = np.concatenate([np.zeros(len(field.disk_radius_m)), cap_angle, cap_angle])
    inflated = radius + clearance_m
    sides = sides_for_tolerance(inflated, tolerance_m)
    first = np.concatenate([[0], np.cumsum(sides)])
    points, previous, following = (np.zeros((int(first[-1]), 2)) for _ in range(3))
    for count in np.unique(sides):
        rows = np.flatnonzero(sides == count)
        angles = phase[rows, None] + 2.0 * np.pi * np.arange(count) / count
        corner_radius = (inflated[rows] + _OUTSIDE_M) / np.cos(np.pi / count)
        ring = center[rows, None, :] + corner_radius[:, None, None] * np.stack(
            [np.cos(angles), np.sin(angles)], axis=-1
        )
        index = first[rows, None] + np.arange(count)
        points[index] = ring
        previous[index] = np.roll(ring, 1, axis=1)
        following[index] = np.roll(ring, -1, axis=1)
    return points, previous, following


def _cross(u: FloatArray, v: FloatArray) -> FloatArray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def shortest_path(
    start_m: ArrayLike,
    goal_m: ArrayLike,
    field: ObstacleField,
    clearance_m: float,
    tolerance_m: float = 0.25,
) -> FloatArray | None:
    """Shortest polyline from start to goal that keeps ``clearance_m`` from every obstacle.

    Args:
        start_m: (2,) ENU start point; must itself be clear.
        goal_m: (2,) ENU goal point; must itself be clear.
        field: the obstacles.
        clearance_m: least distance to keep from every obstacle surface (margin + vehicle radius).
        tolerance_m: bound on how far outside the inflated boundary the path's corners may lie.

    Returns:
        (P, 2) waypoints from start to goal (the straight line when it is clear), or None when no
        collision-free path exists (or the start or goal is not clear).
    """
    start = np.asarray(start_m, dtype=float)
    goal = np.asarray(goal_m, dtype=float)
    ends = np.vstack([start, goal])
    if np.any(field.point_clearance(ends) < clearance_m - _CLEAR_TOL_M):
        return None
    if field.segment_clearance(start[None], goal[None])[0] >= clearance_m - _CLEAR_TOL_M:
        return ends
    corners, prev_corner, next_corner = _corner_nodes(field, clearance_m, tolerance_m)
    keep = field.points_are_clear(corners, clearance_m)
    corners, prev_corner, next_corner = corners[keep], prev_corner[keep], next_corner[keep]
    nodes = np.vstack([ends, corners])
    # Start and goal have no polygon: give them themselves as neighbours, which always passes the filter.
    prev_all = np.vstack([ends, prev_corner])
    next_all = np.vstack([ends, next_corner])
    return _astar(nodes, prev_all, next_all, field, clearance_m)


def _astar(
    nodes: FloatArray, prev_all: FloatArray, next_all: FloatArray, field: ObstacleField, clearance_m: float
) -> FloatArray | None:
    """A* from node 0 to node 1 over sight lines tested lazily, one vectorised query per expansion."""
    count = len(nodes)
    heuristic = lengths(nodes - nodes[1])
    cost = np.full(count, np.inf)
    parent = np.full(count, -1, dtype=np.int64)
    closed = np.zeros(count, dtype=bool)
    cost[0] = 0.0
    heap: list[tuple[float, int]] = [(float(heuristic[0]), 0)]
    while heap:
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        closed[u] = True
        if u == 1:
            return _trace(nodes, parent)
        here = nodes[u]
        to_node = nodes - here
        supporting = _cross(to_node, prev_all - here) * _cross(to_node, next_all - here) >= 0.0
        tentative = cost[u] + lengths(to_node)
        candidates = np.flatnonzero(supporting & ~closed & (tentative < cost))
        if len(candidates) == 0:
            continue
        visible = candidates[_fan_is_clear(field, here, nodes[candidates], clearance_m - _CLEAR_TOL_M)]
        cost[visible] = tentative[visible]
        parent[visible] = u
        for v in visible:
            heapq.heappush(heap, (float(cost[v] + heuristic[v]), int(v)))
    return None


def _trace(nodes: FloatArray, parent: NDArray[np.int64]) -> FloatArray:
    order = [1]
    while order[-1] != 0:
        order.append(int(parent[order[-1]]))
    return nodes[order[::-1]]


def path_length(path_m: FloatArray) -> float:
    """Length of a polyline, metres."""
    return float(np.sum(np.linalg.norm(np.diff(path_m, axis=0), axis=1)))


def smooth_corners(
    path_m: FloatArray,
    field: ObstacleField,
    clearance_m: float,
    turn_radius_m: float,
    max_chord_deg: float = 10.0,
) -> FloatArray:
    """Round each corner of a polyline with a circular arc that stays ``clearance_m`` clear.

    Each arc is tangent to both legs of its corner, uses at most half of either leg (so arcs never
    overlap) and at most ``turn_radius_m``; if its chords are not clear the radius is halved, up
    to three times, and the corner is left sharp after that (the sharp corner is clear already).
    Collinear points are dropped.

    Args:
        path_m: (P, 2) clear polyline, ENU metres.
        field: the obstacles.
        clearance_m: least distance to keep from every obstacle surface.
        turn_radius_m: the turn radius wanted at cruise speed (v² / lateral acceleration).
        max_chord_deg: arc discretisation, degrees of turn per chord.

    Returns:
        (Q, 2) polyline with the same end points.
    """
    corners = []  # (corner, incoming direction, turn, widest radius) of each real corner
    for i in range(1, len(path_m) - 1):
        p0, p1, p2 = path_m[i - 1], path_m[i], path_m[i + 1]
        leg_in, leg_out = p1 - p0, p2 - p1
        len_in, len_out = float(np.linalg.norm(leg_in)), float(np.linalg.norm(leg_out))
        if len_in < 1e-9 or len_out < 1e-9:
            continue
        d_in, d_out = leg_in / len_in, leg_out / len_out
        turn = float(np.arctan2(_cross(d_in, d_out), float(d_in @ d_out)))
        if abs(turn) < 1e-9:
            continue
        half_tan = np.tan(0.5 * abs(turn))
        corners.append((p1, d_in, turn, min(turn_radius_m, 0.5 * min(len_in, len_out) / half_tan)))

    def fillet(corner: tuple[FloatArray, FloatArray, float, float], radius: float) -> FloatArray:
        return _fillet(corner[0], corner[1], turn_rad=corner[2], radius_m=radius, max_chord_deg=max_chord_deg)

    def narrowed(corner: tuple[FloatArray, FloatArray, float, float]) -> FloatArray | None:
        """The widest of the arcs of half, a quarter and an eighth of the widest radius that is clear."""
        for halvings in (1, 2, 3):
            arc = fillet(corner, corner[3] * 0.5**halvings)
            if np.all(field.segment_clearance(arc[:-1], arc[1:]) >= clearance_m - _CLEAR_TOL_M):
                return arc
        return None

    # Every corner's widest arc is tested in one query (most are clear); the rest narrow one by one.
    widest = [fillet(corner, corner[3]) for corner in corners]
    widest_clear = []
    if widest:
        chords = field.segment_clearance(
            np.vstack([arc[:-1] for arc in widest]), np.vstack([arc[1:] for arc in widest])
        )
        parts = np.split(chords, np.cumsum([len(arc) - 1 for arc in widest])[:-1])
        widest_clear = [bool(np.all(part >= clearance_m - _CLEAR_TOL_M)) for part in parts]
    out = [path_m[0]]
    for corner, widest_arc, clear in zip(corners, widest, widest_clear, strict=True):
        arc = widest_arc if clear else narrowed(corner)
        out.extend(arc if arc is not None else [corner[0]])
    out.append(path_m[-1])
    return np.asarray(out)


def _fillet(
    corner: FloatArray,
    d_in: FloatArray,
    *,
    turn_rad: float,
    radius_m: float,
    max_chord_deg: float,
) -> FloatArray:
    """Points of the arc of radius ``radius_m`` tangent to both legs of a corner, in travel order."""
    tangent_len = radius_m * np.tan(0.5 * abs(turn_rad))
    start = corner - d_in * tangent_len
    side = np.sign(turn_rad)
    normal = side * np.array([-d_in[1], d_in[0]])
    center = start + normal * radius_m
    chords = max(1, int(np.ceil(np.degrees(abs(turn_rad)) / max_chord_deg)))
    start_angle = np.arctan2(start[1] - center[1], start[0] - center[0])
    angles = start_angle + side * abs(turn_rad) * np.arange(chords + 1) / chords
    return center + radius_m * np.column_stack([np.cos(angles), np.sin(angles)])


def _fan_is_clear(
    field: ObstacleField, origin_m: ArrayLike, ends_m: ArrayLike, clearance_m: float
) -> NDArray[np.bool_]:
    """Which segments from one origin to each end keep ``clearance_m`` from every obstacle.

    The fast test for a visibility search: it assumes the origin and every end are already
    known to be at least ``clearance_m`` clear (graph nodes are), which reduces the disk test
    to two matrix products, and it tests obstacles nearest first.

    Args:
        field: the obstacles.
        origin_m: (2,) common start of the segments.
        ends_m: (M, 2) other ends.
        clearance_m: least distance to keep from every obstacle surface.

    Returns:
        (M,) booleans.
    """
    origin = np.asarray(origin_m, dtype=float).reshape(2)
    ends = np.asarray(ends_m, dtype=float).reshape(-1, 2)
    clear = np.ones(len(ends), dtype=bool)
    if len(field.disk_radius_m):
        clear = _fan_clear_of_disks(origin, ends, field.disk_center_m, field.disk_radius_m + clearance_m)
    if len(field.capsule_radius_m):
        reach = lengths(ends - origin)
        gap = (
            point_segment_distance(origin[None], field.capsule_a_m, field.capsule_b_m)[0]
            - field.capsule_radius_m
        )
        ray_mid, ray_half = 0.5 * (origin + ends), 0.5 * reach
        cap_mid = 0.5 * (field.capsule_a_m + field.capsule_b_m)
        cap_reach = 0.5 * np.hypot(*(field.capsule_b_m - field.capsule_a_m).T) + field.capsule_radius_m
        for nearest in _nearest_first(gap):
            rows = np.flatnonzero(clear)
            if len(rows) == 0:
                break
            chunk = nearest[gap[nearest] < reach[rows].max() + clearance_m]
            if len(chunk) == 0:
                break
            # Only pairs whose midpoints are near enough can block; the rest are measured exactly.
            lower = distance_matrix(ray_mid[rows], cap_mid[chunk]) - ray_half[rows, None] - cap_reach[chunk]
            ray, cap = np.nonzero(lower < clearance_m + PRUNE_SLACK_M)
            j = chunk[cap]
            d = segment_segment_distance_pairs(
                origin, ends[rows[ray]], field.capsule_a_m[j], field.capsule_b_m[j]
            )
            clear[rows[ray[d - field.capsule_radius_m[j] < clearance_m]]] = False
    return clear


def _nearest_first(distance_m: FloatArray) -> list[NDArray[np.intp]]:
    """Obstacle indices by distance from a fan's origin, in chunks growing fourfold from 32."""
    order = np.argsort(distance_m)
    chunks, start, size = [], 0, _NEAR_CHUNK
    while start < len(order):
        chunks.append(order[start : start + size])
        start += size
        size *= 4
    return chunks


def _fan_clear_of_disks(
    origin: FloatArray, ends: FloatArray, centers: FloatArray, radii: FloatArray
) -> NDArray[np.bool_]:
    """Which segments origin→end miss every disk, given that every end point is outside every disk.

    With clear end points a disk meets a segment only if its centre projects inside the segment
    and lies nearer than its radius to the segment's line, so matrix products decide it. Disks
    are tried nearest first: in a dense field the near ones hide most ends, and only the
    survivors are tested against the farther ones (and only disks within reach of a survivor).
    """
    rel_ends = ends - origin
    length = lengths(rel_ends)
    direction = rel_ends / np.where(length > 0.0, length, 1.0)[:, None]
    rel_centers = centers - origin
    gap = lengths(rel_centers) - radii
    clear = np.ones(len(ends), dtype=bool)
    for nearest in _nearest_first(gap):
        rows = np.flatnonzero(clear)
        if len(rows) == 0:
            break
        chunk = nearest[gap[nearest] < length[rows].max()]
        if len(chunk) == 0:
            break
        clear[rows] = ~_fan_hits(direction[rows], length[rows], rel_centers[chunk], radii[chunk])
    return clear


def _fan_hits(
    direction: FloatArray, length: FloatArray, rel_centers: FloatArray, radii: FloatArray
) -> NDArray[np.bool_]:
    """Whether each ray segment (unit direction, length) from the origin enters any disk."""
    along = direction @ rel_centers.T
    across = np.abs(direction[:, 0:1] * rel_centers[:, 1] - direction[:, 1:2] * rel_centers[:, 0])
    return np.any((across < radii) & (along > 0.0) & (along < length[:, None]), axis=1)
