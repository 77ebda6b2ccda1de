"""Obstacles reduced to disks and capsules, with vectorised clearance of points and segments.

The planner asks two questions millions of times: how far is this point from every obstacle, and
how close does this straight segment come to any obstacle. Both have closed forms when every
obstacle is a disk (a circle) or a capsule (a segment with a half-thickness; a polygon is its
edges as capsules of zero half-thickness plus an inside test). This module makes that reduction
once per mission and answers the questions for many points or segments at a time with numpy.

Everything is in the mission's ENU horizontal plane, metres. Obstacle models are the ones of
``protocols.world`` (``Circle``, ``Segment``, ``Polygon``); they are read by their ``kind`` and
fields, so this module does not depend on how they are validated.

The distance primitives are those of ``protocols.geometry``; what this module adds is what the
planner needs on top: the source obstacle of every minimum (for messages), subsets near a path,
virtual walls, and queries that measure only the obstacles that can matter (exact all the same).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from protocols.geometry import (
    lengths,
    point_segment_distance,
    point_segment_distance_pairs,
    segment_segment_distance,
    segment_segment_distance_pairs,
)

FloatArray = NDArray[np.float64]

_NO_CLEARANCE = np.inf
PRUNE_SLACK_M = 1e-6  # covers rounding in the bounds that rule obstacles out of a segment's minimum


def _points_in_polygon(points: FloatArray, vertices: FloatArray) -> NDArray[np.bool_]:
    """Even-odd rule: which of the (M, 2) points lie inside the simple polygon (V, 2)."""
    x, y = points[:, 0:1], points[:, 1:2]
    x0, y0 = vertices[:, 0], vertices[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    straddles = (y0 > y) != (y1 > y)
    dy = np.where(y1 != y0, y1 - y0, 1.0)
    x_cross = x0 + (y - y0) * (x1 - x0) / dy
    return np.count_nonzero(straddles & (x < x_cross), axis=1) % 2 == 1


@dataclass(frozen=True, eq=False)
class ObstacleField:
    """The mission's obstacles as disks and capsules (ENU metres), each tagged with its source.

    Attributes:
        disk_center_m: (D, 2) circle centres.
        disk_radius_m: (D,) circle radii.
        disk_source: (D,) index of the mission obstacle each disk came from.
        capsule_a_m: (C, 2) first ends of segments (walls and polygon edges).
        capsule_b_m: (C, 2) second ends.
        capsule_radius_m: (C,) half-thickness of each capsule (0 for polygon edges).
        capsule_source: (C,) index of the mission obstacle each capsule came from.
        polygons_m: vertex arrays of the polygons, for the inside test.
        polygon_source: index of the mission obstacle of each polygon.
        descriptions: one short human description per mission obstacle, for messages.
    """

    disk_center_m: FloatArray
    disk_radius_m: FloatArray
    disk_source: NDArray[np.int64]
    capsule_a_m: FloatArray
    capsule_b_m: FloatArray
    capsule_radius_m: FloatArray
    capsule_source: NDArray[np.int64]
    polygons_m: tuple[FloatArray, ...]
    polygon_source: tuple[int, ...]
    descriptions: tuple[str, ...]

    @classmethod
    def from_obstacles(cls, obstacles: Sequence[Any]) -> ObstacleField:
        """Reduce ``protocols.world`` obstacles (circle, segment, polygon) to disks and capsules."""
        centers, radii, disk_src = [], [], []
        cap_a, cap_b, cap_r, cap_src = [], [], [], []
        polygons, poly_src, descriptions = [], [], []
        for index, obstacle in enumerate(obstacles):
            kind = obstacle.kind
            if kind == "circle":
                centers.append(obstacle.center_m)
                radii.append(obstacle.radius_m)
                disk_src.append(index)
                cx, cy = obstacle.center_m
                descriptions.append(
                    f"obstacle {index} (circle R {obstacle.radius_m:g} m at ({cx:g}, {cy:g}))"
                )
            elif kind == "segment":
                cap_a.append(obstacle.start_m)
                cap_b.append(obstacle.end_m)
                cap_r.append(0.5 * obstacle.thickness_m)
                cap_src.append(index)
                (ax, ay), (bx, by) = obstacle.start_m, obstacle.end_m
                descriptions.append(f"obstacle {index} (segment ({ax:g}, {ay:g})-({bx:g}, {by:g}))")
            elif kind == "polygon":
                vertices = np.asarray(obstacle.vertices_m, dtype=float)
                polygons.append(vertices)
                poly_src.append(index)
                cap_a.extend(vertices)
                cap_b.extend(np.roll(vertices, -1, axis=0))
                cap_r.extend([0.0] * len(vertices))
                cap_src.extend([index] * len(vertices))
                descriptions.append(f"obstacle {index} (polygon of {len(vertices)} vertices)")
            else:
                raise ValueError(f"obstacle {index}: unknown kind {kind!r}")
        return cls(
            disk_center_m=np.asarray(centers, dtype=float).reshape(-1, 2),
            disk_radius_m=np.asarray(radii, dtype=float).reshape(-1),
            disk_source=np.asarray(disk_src, dtype=np.int64).reshape(-1),
            capsule_a_m=np.asarray(cap_a, dtype=float).reshape(-1, 2),
            capsule_b_m=np.asarray(cap_b, dtype=float).reshape(-1, 2),
            capsule_radius_m=np.asarray(cap_r, dtype=float).reshape(-1),
            capsule_source=np.asarray(cap_src, dtype=np.int64).reshape(-1),
            polygons_m=tuple(polygons),
            polygon_source=tuple(poly_src),
            descriptions=tuple(descriptions),
        )

    @property
    def is_empty(self) -> bool:
        """True when the mission has no obstacles at all."""
        return len(self.disk_radius_m) == 0 and len(self.capsule_radius_m) == 0

    def subset(self, keep_sources: ArrayLike) -> ObstacleField:
        """The obstacles whose source index is in ``keep_sources`` (indices and descriptions unchanged)."""
        keep = np.asarray(keep_sources, dtype=np.int64).reshape(-1)
        disks = np.isin(self.disk_source, keep)
        caps = np.isin(self.capsule_source, keep)
        polys = [k for k, src in enumerate(self.polygon_source) if src in set(keep.tolist())]
        return ObstacleField(
            disk_center_m=self.disk_center_m[disks],
            disk_radius_m=self.disk_radius_m[disks],
            disk_source=self.disk_source[disks],
            capsule_a_m=self.capsule_a_m[caps],
            capsule_b_m=self.capsule_b_m[caps],
            capsule_radius_m=self.capsule_radius_m[caps],
            capsule_source=self.capsule_source[caps],
            polygons_m=tuple(self.polygons_m[k] for k in polys),
            polygon_source=tuple(self.polygon_source[k] for k in polys),
            descriptions=self.descriptions,
        )

    def near_polyline(self, points_m: ArrayLike, reach_m: float) -> ObstacleField:
        """The obstacles that come within ``reach_m`` of the polyline through ``points_m``.

        Lets later checks that stay within ``reach_m`` of a path ignore the rest of a large field.
        """
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        a, b = pts[:-1], pts[1:]
        near: list[NDArray[np.int64]] = []
        if len(self.disk_radius_m):
            d = point_segment_distance(self.disk_center_m, a, b).min(axis=1)
            near.append(self.disk_source[d - self.disk_radius_m <= reach_m])
        if len(self.capsule_radius_m):
            d = segment_segment_distance(self.capsule_a_m, self.capsule_b_m, a, b).min(axis=1)
            near.append(self.capsule_source[d - self.capsule_radius_m <= reach_m])
        return self.subset(np.concatenate(near) if near else np.zeros(0, dtype=np.int64))

    def with_capsules(
        self, a_m: ArrayLike, b_m: ArrayLike, radius_m: float, description: str
    ) -> ObstacleField:
        """A copy with extra capsules (e.g. a virtual wall that forces a team to one side).

        The extra capsules share one new source index whose description is ``description``.
        """
        a = np.asarray(a_m, dtype=float).reshape(-1, 2)
        b = np.asarray(b_m, dtype=float).reshape(-1, 2)
        source = len(self.descriptions)
        return ObstacleField(
            disk_center_m=self.disk_center_m,
            disk_radius_m=self.disk_radius_m,
            disk_source=self.disk_source,
            capsule_a_m=np.vstack([self.capsule_a_m, a]),
            capsule_b_m=np.vstack([self.capsule_b_m, b]),
            capsule_radius_m=np.concatenate([self.capsule_radius_m, np.full(len(a), radius_m)]),
            capsule_source=np.concatenate([self.capsule_source, np.full(len(a), source)]),
            polygons_m=self.polygons_m,
            polygon_source=self.polygon_source,
            descriptions=(*self.descriptions, description),
        )

    def point_clearance(self, points_m: ArrayLike) -> FloatArray:
        """Clearance of each point from the nearest obstacle surface (negative inside), metres.

        Args:
            points_m: (M, 2) ENU points.

        Returns:
            (M,) clearances; +inf when there are no obstacles.
        """
        clearance, _ = self.point_clearance_and_source(points_m)
        return clearance

    def point_clearance_and_source(self, points_m: ArrayLike) -> tuple[FloatArray, NDArray[np.int64]]:
        """Clearance of each point (see :meth:`point_clearance`) and its nearest obstacle (-1: none)."""
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        best = np.full(len(pts), _NO_CLEARANCE)
        source = np.full(len(pts), -1, dtype=np.int64)
        if len(self.disk_radius_m):
            d = lengths(pts[:, None, :] - self.disk_center_m[None, :, :]) - self.disk_radius_m
            source, best = _take_min(d, self.disk_source, best, source)
        if len(self.capsule_radius_m):
            d = point_segment_distance(pts, self.capsule_a_m, self.capsule_b_m) - self.capsule_radius_m
            source, best = _take_min(d, self.capsule_source, best, source)
        for vertices, poly in zip(self.polygons_m, self.polygon_source, strict=True):
            inside = _points_in_polygon(pts, vertices)
            best = np.where(inside, -np.abs(best), best)
            source = np.where(inside, poly, source)
        return best, source

    def points_are_clear(self, points_m: ArrayLike, clearance_m: float) -> NDArray[np.bool_]:
        """Which points keep ``clearance_m`` (> 0) from every obstacle; scales to many points and obstacles.

        Disks are found through a k-d tree of their centres (only those within the largest radius
        plus the clearance are compared), and capsules through a k-d tree of the points (only
        points within a capsule's half-length plus its radius plus the clearance of its midpoint
        are compared), so memory and time stay proportional to the near pairs. A point inside a
        polygon is not clear.
        """
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        clear = np.ones(len(pts), dtype=bool)
        if len(self.disk_radius_m):
            reach = float(self.disk_radius_m.max()) + clearance_m
            pairs = cKDTree(pts).sparse_distance_matrix(
                cKDTree(self.disk_center_m), reach, output_type="ndarray"
            )
            blocked = pairs["v"] < self.disk_radius_m[pairs["j"]] + clearance_m
            clear[pairs["i"][blocked]] = False
        rows = np.flatnonzero(clear)
        if len(self.capsule_radius_m) and len(rows):
            a, b = self.capsule_a_m, self.capsule_b_m
            reach = 0.5 * np.hypot(*(b - a).T) + self.capsule_radius_m + clearance_m
            near = cKDTree(pts[rows]).query_ball_point(0.5 * (a + b), reach)
            point = np.concatenate([np.asarray(n, dtype=np.intp) for n in near])
            capsule = np.repeat(np.arange(len(near)), [len(n) for n in near])
            d = point_segment_distance_pairs(pts[rows][point], a[capsule], b[capsule])
            clear[rows[point[d - self.capsule_radius_m[capsule] < clearance_m]]] = False
        for vertices in self.polygons_m:
            rows = np.flatnonzero(clear)
            clear[rows[_points_in_polygon(pts[rows], vertices)]] = False
        return clear

    def segment_clearance(self, seg_a_m: ArrayLike, seg_b_m: ArrayLike) -> FloatArray:
        """Least clearance along each straight segment, metres (≤ 0 where it touches an obstacle).

        A segment with an end inside a polygon has a negative clearance (minus its end's distance
        to the polygon's edges), so a move wholly inside a polygon is not clear either: measured
        by the edges alone, a formation whose wingmen flew inside a 6 m wide block, more than the
        clearance from its sides, was "clear" there (issue 11, class 6).

        Args:
            seg_a_m: (M, 2) first ends.
            seg_b_m: (M, 2) second ends.

        Returns:
            (M,) clearances; +inf when there are no obstacles.
        """
        clearance, _ = self.segment_clearance_and_source(seg_a_m, seg_b_m)
        return clearance

    def segment_clearance_and_source(
        self, seg_a_m: ArrayLike, seg_b_m: ArrayLike, cap_m: float = np.inf
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """Least clearance along each segment (as :meth:`segment_clearance`) and the obstacle it is to.

        Exact, but only the obstacles that could be the nearest are measured. Bounds from the
        segments' and the obstacles' midpoints and half-lengths rule the others out (their
        clearance is provably larger than that to some other obstacle): first for the box around
        all the segments' midpoints, then per segment. So a rollout among many obstacles costs
        about one distance per segment and nearby obstacle. Ties go to the first obstacle, disks
        before capsules, as in a full comparison.

        With a finite ``cap_m``, a clearance of ``cap_m`` or more is reported as ``cap_m`` (source
        −1): a caller that only compares clearances with a threshold below the cap gets the same
        answers, and obstacles farther than the cap need not be measured at all.
        """
        a = np.asarray(seg_a_m, dtype=float).reshape(-1, 2)
        b = np.asarray(seg_b_m, dtype=float).reshape(-1, 2)
        best = np.full(len(a), _NO_CLEARANCE)
        source = np.full(len(a), -1, dtype=np.int64)
        if self.is_empty or len(a) == 0:
            return best, source
        bounds = self._bounds
        mid, half = 0.5 * (a + b), 0.5 * _norm(b - a)
        # Box test: no midpoint is farther from an obstacle's midpoint than the box's far corner,
        # so an obstacle nearer than its far corner bounds every segment's clearance.
        x, y = mid[:, 0], mid[:, 1]  # (column reductions: numpy's axis-0 ones on (M, 2) are slow)
        lo, hi = np.array([x.min(), y.min()]), np.array([x.max(), y.max()])
        upper_all = float((_far_corner(bounds.mid_m, lo, hi) - bounds.radius_m).min())
        reach_all = min(upper_all, cap_m) + float(half.max()) + PRUNE_SLACK_M
        near = np.flatnonzero(_box_distance(bounds.mid_m, lo, hi) - bounds.reach_m <= reach_all)
        if len(near):
            # Per segment, (K, M) layouts: reductions over obstacles run along the long axis.
            gap = distance_matrix(bounds.mid_m[near], mid)
            # Clearance to an obstacle is at most the cap, or the midpoints' distance less its radius...
            if np.isfinite(cap_m):
                upper = cap_m + PRUNE_SLACK_M
            else:
                upper = (gap - bounds.radius_m[near, None]).min(axis=0) + PRUNE_SLACK_M
            # ...and at least that distance less both half-lengths and the radius.
            cols, rows = np.nonzero(gap - bounds.reach_m[near, None] - half <= upper)
            j = near[cols]
            disk = j < len(self.disk_radius_m)
            value = np.empty(len(j))
            k, r = j[disk], rows[disk]
            value[disk] = (
                point_segment_distance_pairs(self.disk_center_m[k], a[r], b[r]) - self.disk_radius_m[k]
            )
            k, r = j[~disk] - len(self.disk_radius_m), rows[~disk]
            value[~disk] = (
                segment_segment_distance_pairs(a[r], b[r], self.capsule_a_m[k], self.capsule_b_m[k])
                - self.capsule_radius_m[k]
            )
            # Per segment the least value, and the first obstacle on ties (disks before capsules,
            # in field order, as ``j`` numbers them).
            np.minimum.at(best, rows, value)
            tie = value == best[rows]
            first = np.full(len(a), len(bounds.source))
            np.minimum.at(first, rows[tie], j[tie])
            hit = first < len(bounds.source)
            source[hit] = bounds.source[first[hit]]
        if np.isfinite(cap_m):
            far = best >= cap_m
            best[far], source[far] = cap_m, -1
        self._fold_polygon_insides(a, b, best, source)
        return best, source

    def _fold_polygon_insides(
        self, a: FloatArray, b: FloatArray, best: FloatArray, source: NDArray[np.int64]
    ) -> None:
        """Make the clearance of every segment with an end inside a polygon negative, in place.

        Only ends inside a polygon's bounding box are given the inside test.
        """
        for vertices, poly in zip(self.polygons_m, self.polygon_source, strict=True):
            lo, hi = self._polygon_boxes[poly]
            for end in (a, b):
                x, y = end[:, 0], end[:, 1]
                near = np.flatnonzero((x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]))
                if len(near) == 0:
                    continue
                inside = near[_points_in_polygon(end[near], vertices)]
                best[inside] = -np.abs(best[inside])
                source[inside] = poly

    @cached_property
    def _polygon_boxes(self) -> dict[int, tuple[FloatArray, FloatArray]]:
        """Each polygon's bounding box (least and greatest corner), by source index."""
        return {
            poly: (vertices.min(axis=0), vertices.max(axis=0))
            for vertices, poly in zip(self.polygons_m, self.polygon_source, strict=True)
        }

    @cached_property
    def _bounds(self) -> _Bounds:
        return _Bounds.of(self)


@dataclass(frozen=True)
class _Bounds:
    """Disks then capsules as midpoints with radii, for the bounds that prune clearance queries.

    Attributes:
        mid_m: (K, 2) disk centres, then capsule midpoints.
        radius_m: (K,) disk radii, then capsule half-thicknesses.
        reach_m: (K,) how far an obstacle's surface reaches beyond its midpoint's distance less
            the radius: the radius, plus a capsule's half-length.
        source: (K,) mission obstacle index of each.
    """

    mid_m: FloatArray
    radius_m: FloatArray
    reach_m: FloatArray
    source: NDArray[np.int64]

    @classmethod
    def of(cls, field: ObstacleField) -> _Bounds:
        half = 0.5 * np.hypot(*(field.capsule_b_m - field.capsule_a_m).T)
        return cls(
            mid_m=np.vstack([field.disk_center_m, 0.5 * (field.capsule_a_m + field.capsule_b_m)]),
            radius_m=np.concatenate([field.disk_radius_m, field.capsule_radius_m]),
            reach_m=np.concatenate([field.disk_radius_m, half + field.capsule_radius_m]),
            source=np.concatenate([field.disk_source, field.capsule_source]),
        )


def _box_distance(points: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """Distance from each point (K, 2) to the axis-aligned box [lo, hi] (0 inside), shape (K,)."""
    gap = np.maximum(np.maximum(lo - points, points - hi), 0.0)
    return np.hypot(gap[:, 0], gap[:, 1])


def _far_corner(points: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """Distance from each point (K, 2) to the farthest point of the box [lo, hi], shape (K,)."""
    gap = np.maximum(np.abs(points - lo), np.abs(points - hi))
    return np.hypot(gap[:, 0], gap[:, 1])


def distance_matrix(points: FloatArray, others: FloatArray) -> FloatArray:
    """Distances between each of M points (M, 2) and each of K others (K, 2), shape (M, K).

    For pruning bounds (with ``PRUNE_SLACK_M``): the plain root of the sum of squares, within an
    ulp or so of the exact distance and several times faster than ``np.hypot``.
    """
    dx = points[:, 0:1] - others[:, 0]
    dy = points[:, 1:2] - others[:, 1]
    return np.sqrt(dx * dx + dy * dy)


def _norm(vectors: FloatArray) -> FloatArray:
    """Lengths of (M, 2) vectors, for pruning bounds (as :func:`distance_matrix`)."""
    x, y = vectors[:, 0], vectors[:, 1]
    return np.sqrt(x * x + y * y)


def _take_min(
    distances: FloatArray, sources: NDArray[np.int64], best: FloatArray, best_source: NDArray[np.int64]
) -> tuple[NDArray[np.int64], FloatArray]:
    """Fold an (M, K) distance matrix into the running per-row minimum and its source index."""
    column = np.argmin(distances, axis=1)
    value = distances[np.arange(len(distances)), column]
    better = value < best
    return np.where(better, sources[column], best_source), np.where(better, value, best)
