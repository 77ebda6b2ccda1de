"""Obstacle fields a user would put across a route, for the seeded mission generator.

Each field is drawn in the route's own frame (x along the first leg from its start, y to the
left, metres) around a point ``at_m`` along that leg, then turned and moved into the mission's ENU
frame by :class:`RouteFrame`. The kinds are the shapes the issue's user missions met: a polygon,
a long block across the route, a thin wall, a corridor of two walls along it, an L of two walls,
one large circle in the way (a split field), a gap between two circles, and a field of random
circles and walls beside the route (:func:`tests.support.obstacle_fields.random_obstacles`).

Documents, not models: every obstacle is the plain dict a mission file holds, so a generated
mission is written and loaded exactly as a user's file is.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from protocols.world import Circle, Obstacle, Polygon, Segment
from tests.support.obstacle_fields import KeepClear, random_obstacles

FieldKind = Literal["none", "polygon", "block", "wall", "corridor", "l_wall", "split", "gap", "random"]
FIELD_KINDS: tuple[FieldKind, ...] = (
    "none",
    "polygon",
    "block",
    "wall",
    "corridor",
    "l_wall",
    "split",
    "gap",
    "random",
)
WALL_THICKNESS_M = (0.2, 0.4)


@dataclass(frozen=True)
class RouteFrame:
    """The first leg's frame: origin at the leader's start, x along ``heading_rad`` (ENU, paper ψ)."""

    origin_m: tuple[float, float]
    heading_rad: float

    def to_enu(self, x_m: float, y_m: float) -> list[float]:
        """ENU (x, y) of a route-frame point, rounded to the millimetre as a user would write it."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return [
            round(self.origin_m[0] + c * x_m - s * y_m, 3),
            round(self.origin_m[1] + s * x_m + c * y_m, 3),
        ]

    def from_enu(self, points_m: np.ndarray) -> np.ndarray:
        """Route-frame (x, y) of ENU points (M, 2+)."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        d = np.asarray(points_m, dtype=float)[:, :2] - np.asarray(self.origin_m)
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=-1)


def _segment(frame: RouteFrame, a: tuple[float, float], b: tuple[float, float], thickness_m: float) -> dict:
    return {
        "kind": "segment",
        "start_m": frame.to_enu(*a),
        "end_m": frame.to_enu(*b),
        "thickness_m": round(thickness_m, 2),
    }


def _polygon(frame: RouteFrame, corners: list[tuple[float, float]]) -> dict:
    return {"kind": "polygon", "vertices_m": [frame.to_enu(x, y) for x, y in corners]}


def _circle(frame: RouteFrame, centre: tuple[float, float], radius_m: float) -> dict:
    return {"kind": "circle", "center_m": frame.to_enu(*centre), "radius_m": round(radius_m, 2)}


def _polygon_field(rng: np.random.Generator, frame: RouteFrame, at_m: float) -> list[dict]:
    """A building footprint of 3-6 corners, 2-4 m across its middle, a little off the route."""
    corners = int(rng.integers(3, 7))
    radius = rng.uniform(2.0, 4.0)
    lateral = rng.uniform(-2.0, 2.0)
    turn = rng.uniform(0.0, 2.0 * math.pi)
    angles = turn + np.arange(corners) * 2.0 * math.pi / corners + rng.uniform(-0.3, 0.3, corners)
    radii = radius * rng.uniform(0.8, 1.2, corners)
    return [
        _polygon(
            frame,
            [(at_m + r * math.cos(a), lateral + r * math.sin(a)) for r, a in zip(radii, angles, strict=True)],
        )
    ]


def _block_field(rng: np.random.Generator, frame: RouteFrame, at_m: float) -> list[dict]:
    """A long building across the route: 8-20 m wide, 1-3 m deep (the issue's elongated obstacle)."""
    half_width, half_depth = rng.uniform(4.0, 10.0), rng.uniform(0.5, 1.5)
    lateral = rng.uniform(-3.0, 3.0)
    corners = [
        (-half_depth, -half_width),
        (half_depth, -half_width),
        (half_depth, half_width),
        (-half_depth, half_width),
    ]
    return [_polygon(frame, [(at_m + x, lateral + y) for x, y in corners])]


def _wall_field(rng: np.random.Generator, frame: RouteFrame, at_m: float) -> list[dict]:
    """A thin wall across the route, 8-16 m long, its middle up to 3 m off the route."""
    half, lateral, slant = rng.uniform(4.0, 8.0), rng.uniform(-3.0, 3.0), rng.uniform(-0.4, 0.4)
    dx, dy = half * math.sin(slant), half * math.cos(slant)
    thickness = rng.uniform(*WALL_THICKNESS_M)
    return [_segment(frame, (at_m - dx, lateral - dy), (at_m + dx, lateral + dy), thickness)]


def _corridor_field(rng: np.random.Generator, frame: RouteFrame, at_m: float) -> list[dict]:
    """Two walls along the route, 5-8 m apart and 10-14 m long: wide formations go single file."""
    half_gap, half_length = rng.uniform(2.5, 4.0), rng.uniform(5.0, 7.0)
    thickness = rng.uniform(*WALL_THICKNESS_M)
    return [
        _segment(
            frame, (at_m - half_length, side * half_gap), (at_m + half_length, side * half_gap), thickness
        )
        for side in (-1.0, 1.0)
    ]


def _l_wall_field(rng: np.random.Generator, frame: RouteFrame, at_m: float) -> list[dict]:
    """An L of two walls: one across the route from one side, one along the route from its end."""
    side = 1.0 if rng.random() < 0.5 else -1.0
    across, along = rng.uniform(5.0, 9.0), rng.uniform(4.0, 8.0)
    corner = (at_m, side * rng.uniform(2.0, 4.0))
    tip = (at_m, corner[1] - side * across)
    thickness = rng.uniform(*WALL_THICKNESS_M)
    return [
        _segment(frame, tip, corner, thickness),
        _segment(frame, corner, (at_m + along, corner[1]), thickness),
    ]


def _split_field(rng: np.random.Generator, frame: RouteFrame, at_m: float) -> list[dict]:
    """One large circle on the route (S3 case 1's kind), radius 3-6 m, up to 1 m off the route."""
    return [_circle(frame, (at_m, rng.uniform(-1.0, 1.0)), rng.uniform(3.0, 6.0))]


def _gap_field(rng: np.random.Generator, frame: RouteFrame, at_m: float) -> list[dict]:
    """Two circles of 2.5-5 m radius leaving a 4-8 m gap on the route (S3 case 2's kind)."""
    gap, lateral = rng.uniform(4.0, 8.0), rng.uniform(-1.0, 1.0)
    radii = rng.uniform(2.5, 5.0, 2)
    return [
        _circle(frame, (at_m, lateral + side * (gap / 2.0 + r)), r)
        for side, r in zip((-1.0, 1.0), radii, strict=True)
    ]


def _random_field(
    rng: np.random.Generator, frame: RouteFrame, at_m: float, keep_clear_m: np.ndarray
) -> list[dict]:
    """3-5 circles and walls within 10 m of the route's middle, clear of a 3 m lane on the route and
    of every start and goal slot (route-frame points ``keep_clear_m``)."""
    lane = np.array([[x, 0.0] for x in np.linspace(at_m - 12.0, at_m + 12.0, 100)])
    obstacles = random_obstacles(
        rng,
        int(rng.integers(3, 6)),
        x_m=(at_m - 8.0, at_m + 8.0),
        y_m=(-10.0, 10.0),
        circle_share=0.6,
        radius_m=(1.0, 3.0),
        half_length_m=(1.5, 4.0),
        thickness_m=0.2,
        keep_clear=[KeepClear(lane, 2.5), KeepClear(keep_clear_m, 3.0)],
    )
    return [_entry(frame, o) for o in obstacles]


def _entry(frame: RouteFrame, obstacle: Obstacle) -> dict:
    if isinstance(obstacle, Circle):
        return _circle(frame, obstacle.center_m, obstacle.radius_m)
    if isinstance(obstacle, Segment):
        return _segment(frame, obstacle.start_m, obstacle.end_m, obstacle.thickness_m)
    assert isinstance(obstacle, Polygon)
    return _polygon(frame, [tuple(v) for v in obstacle.vertices_m])


_DRAW: dict[str, Callable[[np.random.Generator, RouteFrame, float], list[dict]]] = {
    "polygon": _polygon_field,
    "block": _block_field,
    "wall": _wall_field,
    "corridor": _corridor_field,
    "l_wall": _l_wall_field,
    "split": _split_field,
    "gap": _gap_field,
}


def draw_field(
    kind: FieldKind, rng: np.random.Generator, frame: RouteFrame, at_m: float, keep_clear_m: np.ndarray
) -> list[dict]:
    """The obstacle entries of a field of ``kind`` centred ``at_m`` along the first leg.

    Args:
        kind: one of :data:`FIELD_KINDS` ("none" gives no obstacle).
        rng: the mission's random stream.
        frame: the first leg's frame.
        at_m: distance along the first leg of the field's middle, metres.
        keep_clear_m: route-frame (x, y) points the random field keeps clear of (starts, goal slots).
    """
    if kind == "none":
        return []
    if kind == "random":
        return _random_field(rng, frame, at_m, keep_clear_m)
    return _DRAW[kind](rng, frame, at_m)
