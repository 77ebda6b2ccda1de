"""The planner's clearance queries (gcs.core.obstacle_field) against a plain all-pairs computation.

The planner measures only the obstacles that can be nearest to a segment (bounds, k-d trees) and
may cap what it measures; these tests hold it to the all-pairs answer of protocols.geometry,
value for value and source for source, on seeded random fields of circles, walls and polygons.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.core.obstacle_field import ObstacleField
from gcs.core.polyline import Polyline, drop_collinear
from protocols.geometry import point_segment_distance, segment_segment_distance
from protocols.world import Polygon
from tests.support.obstacle_fields import random_obstacles


def _field(seed: int) -> ObstacleField:
    rng = np.random.default_rng(seed)
    obstacles = random_obstacles(
        rng,
        int(rng.integers(1, 40)),
        x_m=(0.0, 100.0),
        y_m=(0.0, 100.0),
        circle_share=0.5,
        radius_m=(0.5, 6.0),
        half_length_m=(0.5, 30.0),
        thickness_m=float(rng.uniform(0.0, 1.0)),
    )
    x, y = rng.uniform(20.0, 80.0, 2)
    obstacles.append(Polygon(vertices_m=[(x, y), (x + 8.0, y), (x + 8.0, y + 5.0), (x + 3.0, y + 9.0)]))
    return ObstacleField.from_obstacles(obstacles)


def _segments(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A random walk (consecutive moves, like a rollout) and some long random segments."""
    rng = np.random.default_rng(seed + 1)
    walk = np.cumsum(rng.normal(0.0, 0.5, (400, 2)), axis=0) + rng.uniform(0.0, 100.0, 2)
    a = np.vstack([walk[:-1], rng.uniform(-10.0, 110.0, (50, 2))])
    b = np.vstack([walk[1:], rng.uniform(-10.0, 110.0, (50, 2))])
    return a, b


def _all_pairs(
    field: ObstacleField, a: np.ndarray, b: np.ndarray, cap_m: float = np.inf
) -> tuple[np.ndarray, np.ndarray]:
    """Least clearance and its source over every disk and capsule: disks first, first on ties;
    from the cap on, the cap and no source; negative for a segment with an end inside a polygon."""
    columns = [
        point_segment_distance(field.disk_center_m, a, b).T - field.disk_radius_m,
        segment_segment_distance(a, b, field.capsule_a_m, field.capsule_b_m) - field.capsule_radius_m,
    ]
    sources = np.concatenate([field.disk_source, field.capsule_source])
    every = np.concatenate(columns, axis=1)
    nearest = np.argmin(every, axis=1)
    value, source = every[np.arange(len(a)), nearest], sources[nearest]
    far = value >= cap_m
    value[far], source[far] = cap_m, -1
    for vertices, poly in zip(field.polygons_m, field.polygon_source, strict=True):
        inside = np.array([_inside(p, vertices) or _inside(q, vertices) for p, q in zip(a, b, strict=True)])
        value[inside], source[inside] = -np.abs(value[inside]), poly
    return value, source


def _inside(point: np.ndarray, vertices: np.ndarray) -> bool:
    """Even-odd rule, one edge at a time."""
    x, y = point
    crossings = 0
    for (x0, y0), (x1, y1) in zip(vertices, np.roll(vertices, -1, axis=0), strict=True):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            crossings += 1
    return crossings % 2 == 1


@pytest.mark.parametrize("seed", range(12))
def test_a_move_inside_a_polygon_is_not_clear(seed: int) -> None:
    field = _field(seed)
    vertices = field.polygons_m[-1]
    centre = vertices.mean(axis=0)
    value, source = field.segment_clearance_and_source(centre[None], (centre + 0.1)[None])
    assert value[0] < 0.0 and source[0] == field.polygon_source[-1]


@pytest.mark.parametrize("seed", range(12))
def test_capped_segment_clearance_is_exact_below_the_cap(seed: int) -> None:
    field = _field(seed)
    a, b = _segments(seed)
    cap = 2.5
    value, source = field.segment_clearance_and_source(a, b, cap)
    expected_value, expected_source = _all_pairs(field, a, b, cap)
    near = expected_value < cap
    assert np.any(near) and not np.all(near)  # the cap matters in this field
    np.testing.assert_array_equal(value, expected_value)
    np.testing.assert_array_equal(source, expected_source)


@pytest.mark.parametrize("seed", range(12))
def test_points_are_clear_as_their_clearance_says(seed: int) -> None:
    field = _field(seed)
    points = np.random.default_rng(seed + 2).uniform(-10.0, 110.0, (3000, 2))
    for clearance in (0.5, 2.0):
        expected = field.point_clearance(points) >= clearance
        assert np.any(expected) and not np.all(expected)
        np.testing.assert_array_equal(field.points_are_clear(points, clearance), expected)


def test_dropping_collinear_points_keeps_the_corners_and_the_ends() -> None:
    corner = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [3.0, 1.0], [3.0, 2.5], [2.0, 3.5]])
    np.testing.assert_array_equal(drop_collinear(corner), [[0.0, 0.0], [3.0, 0.0], [3.0, 2.5], [2.0, 3.5]])
    # Going back on itself is a turn, not a straight run.
    back = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.0]])
    np.testing.assert_array_equal(drop_collinear(back), back)


def test_position_and_heading_together_equal_each_alone() -> None:
    rng = np.random.default_rng(9)
    path = Polyline.through(np.cumsum(rng.normal(size=(12, 2)) * 5.0, axis=0))
    s = np.linspace(-3.0, path.length_m + 3.0, 257)
    points, heading = path.at_and_heading(s)
    assert np.array_equal(points, path.at(s))
    assert np.array_equal(heading, path.heading(s))
