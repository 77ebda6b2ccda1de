"""A planar polyline parametrised by arc length: positions and smoothed headings at any distance along it.

Plans are expressed along the leader's path by arc length (metres from its start), and team paths
are followed by arc length from the moment a team forms, so both need ``at(s)`` and ``heading(s)``.
Beyond either end the path holds its end point (a vehicle that has arrived hovers there).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from gcs.core.obstacle_field import FloatArray
from protocols.geometry import lengths

_HEADING_BASE_M = 1.0  # headings are taken over a chord of twice this, so corners turn smoothly


@dataclass(frozen=True, eq=False)
class Polyline:
    """Waypoints (P, 2) ENU metres, P ≥ 2, and their cumulative arc length (P,)."""

    points_m: FloatArray
    arc_m: FloatArray
    _x: FloatArray = field(init=False, repr=False)  # contiguous coordinates, for np.interp
    _y: FloatArray = field(init=False, repr=False)
    _first_direction: FloatArray = field(init=False, repr=False)  # unit vector of the first leg

    def __post_init__(self) -> None:
        object.__setattr__(self, "_x", np.ascontiguousarray(self.points_m[:, 0]))
        object.__setattr__(self, "_y", np.ascontiguousarray(self.points_m[:, 1]))
        first = self.points_m[1] - self.points_m[0]
        length = float(np.linalg.norm(first))
        object.__setattr__(self, "_first_direction", first / length if length > 0.0 else np.zeros(2))

    @classmethod
    def through(cls, points_m: ArrayLike) -> Polyline:
        """The polyline through ``points_m``, dropping repeated points."""
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        keep = np.concatenate([[True], lengths(np.diff(pts, axis=0)) > 1e-9])
        pts = pts[keep]
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
        arc = np.concatenate([[0.0], np.cumsum(lengths(np.diff(pts, axis=0)))])
        return cls(points_m=pts, arc_m=arc)

    @property
    def length_m(self) -> float:
        """Total length, metres."""
        return float(self.arc_m[-1])

    def at(self, s_m: ArrayLike) -> FloatArray:
        """Points at arc lengths ``s_m`` (clamped to the ends), shape (..., 2)."""
        s = np.asarray(s_m, dtype=float)  # np.interp holds the end values beyond either end
        out = np.empty((*s.shape, 2))
        out[..., 0] = np.interp(s, self.arc_m, self._x)
        out[..., 1] = np.interp(s, self.arc_m, self._y)
        return out

    def at_extended(self, s_m: ArrayLike) -> FloatArray:
        """Like :meth:`at`, but before the start the path continues straight back along its first leg."""
        s = np.asarray(s_m, dtype=float)
        return self.at(s) + np.minimum(s, 0.0)[..., None] * self._first_direction

    def heading(self, s_m: ArrayLike) -> FloatArray:
        """ENU heading (radians, 0 = east, counter-clockwise) of the chord around each ``s_m``."""
        ends = self._chord_ends(np.asarray(s_m, dtype=float))  # both ends in one interpolation
        x, y = np.interp(ends, self.arc_m, self._x), np.interp(ends, self.arc_m, self._y)
        return np.arctan2(y[0] - y[1], x[0] - x[1])

    def at_and_heading(self, s_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """:meth:`at` and :meth:`heading` of the same arc lengths, with one interpolation per coordinate."""
        s = np.asarray(s_m, dtype=float)
        where = np.concatenate([s[None], self._chord_ends(s)])
        x, y = np.interp(where, self.arc_m, self._x), np.interp(where, self.arc_m, self._y)
        return np.stack([x[0], y[0]], axis=-1), np.arctan2(y[1] - y[2], x[1] - x[2])

    def _chord_ends(self, s: FloatArray) -> FloatArray:
        """The far and near ends of the heading chord around each arc length, stacked: (2, ...)."""
        lo = np.minimum(np.maximum(s - _HEADING_BASE_M, 0.0), max(self.length_m - 2 * _HEADING_BASE_M, 0.0))
        hi = np.minimum(lo + 2 * _HEADING_BASE_M, self.length_m)
        return np.stack([hi, lo])


def drop_collinear(points_m: ArrayLike, tolerance_rad: float = 1e-9) -> FloatArray:
    """The points (P, 2) without those where the polyline goes straight on (turn below ``tolerance_rad``).

    The polyline through the result covers the same set of points (up to the tolerance), with
    fewer vertices: a chain of capsules along it becomes one capsule per straight run.
    """
    pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if len(pts) < 3:
        return pts
    d_in, d_out = pts[1:-1] - pts[:-2], pts[2:] - pts[1:-1]
    cross = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
    dot = np.einsum("pk,pk->p", d_in, d_out)
    straight = (np.abs(np.arctan2(cross, dot)) < tolerance_rad) & (dot > 0.0)
    return pts[np.concatenate([[True], ~straight, [True]])]
