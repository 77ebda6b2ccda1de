"""Tests of the leader's shortest path (visibility graph + A*) and its corner rounding."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from gcs.core.obstacle_field import ObstacleField
from gcs.core.visibility import path_length, shortest_path, sides_for_tolerance, smooth_corners
from protocols.geometry import distance_to_obstacles
from protocols.world import Circle, Polygon, Segment


def _min_clearance(path: np.ndarray, obstacles: list, step_m: float = 0.05) -> float:
    """Least clearance along a polyline, measured with the shared geometry module (independent)."""
    points = [path[0]]
    for a, b in pairwise(path):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step_m)))
        points.extend(a + (b - a) * t for t in np.linspace(0.0, 1.0, n)[1:])
    return float(np.min(distance_to_obstacles(np.asarray(points), obstacles)))


def test_straight_line_when_clear() -> None:
    obstacles = [Circle(center_m=(50.0, 50.0), radius_m=5.0)]
    path = shortest_path((0.0, 0.0), (100.0, 0.0), ObstacleField.from_obstacles(obstacles), 2.0)
    np.testing.assert_allclose(path, [[0.0, 0.0], [100.0, 0.0]])


def test_around_a_circle_is_near_the_true_shortest_path() -> None:
    # Start and goal 15 m and 35 m from a circle R 10 + clearance 2: the exact shortest path is
    # two tangents and an arc of the inflated circle.
    obstacles = [Circle(center_m=(50.0, 50.0), radius_m=10.0)]
    start, goal, r = np.array([50.0, 65.0]), np.array([50.0, 15.0]), 12.0
    path = shortest_path(start, goal, ObstacleField.from_obstacles(obstacles), 2.0, tolerance_m=0.1)
    d1, d2 = 15.0, 35.0
    arc = np.pi - np.arccos(r / d1) - np.arccos(r / d2)
    exact = np.sqrt(d1**2 - r**2) + np.sqrt(d2**2 - r**2) + r * arc
    assert exact <= path_length(path) <= exact + 0.5
    assert _min_clearance(path, obstacles) >= 2.0 - 1e-6


def test_around_walls_and_polygons() -> None:
    obstacles = [
        Segment(start_m=(-20.0, 10.0), end_m=(20.0, 10.0), thickness_m=0.5),
        Polygon(vertices_m=[(-5.0, 20.0), (5.0, 20.0), (5.0, 30.0), (-5.0, 30.0)]),
    ]
    path = shortest_path((0.0, 0.0), (0.0, 40.0), ObstacleField.from_obstacles(obstacles), 1.0)
    assert path is not None
    assert _min_clearance(path, obstacles) >= 1.0 - 1e-6
    assert path_length(path) < 2 * 40.0


def test_enclosed_goal_has_no_path() -> None:
    ring = [
        Circle(center_m=(10 * np.cos(a), 10 * np.sin(a)), radius_m=2.0) for a in np.linspace(0, 2 * np.pi, 16)
    ]
    assert shortest_path((50.0, 0.0), (0.0, 0.0), ObstacleField.from_obstacles(ring), 1.0) is None


def test_goal_inside_an_obstacle_has_no_path() -> None:
    field = ObstacleField.from_obstacles([Circle(center_m=(0.0, 0.0), radius_m=3.0)])
    assert shortest_path((50.0, 0.0), (1.0, 0.0), field, 1.0) is None


@pytest.mark.parametrize(("radius", "tolerance"), [(1.0, 0.25), (12.0, 0.25), (12.0, 0.05), (100.0, 0.1)])
def test_polygon_approximation_error_is_bounded(radius: float, tolerance: float) -> None:
    sides = sides_for_tolerance(radius, tolerance)
    assert sides % 2 == 0
    assert radius / np.cos(np.pi / sides) - radius <= tolerance + 1e-12 or sides == 64


def test_smoothing_stays_clear_and_keeps_the_ends() -> None:
    obstacles = [Circle(center_m=(50.0, 50.0), radius_m=10.0), Circle(center_m=(30.0, 30.0), radius_m=6.0)]
    field = ObstacleField.from_obstacles(obstacles)
    raw = shortest_path((50.0, 70.0), (20.0, 10.0), field, 2.0)
    smooth = smooth_corners(raw, field, 2.0, turn_radius_m=8.0)
    np.testing.assert_allclose(smooth[[0, -1]], raw[[0, -1]])
    assert _min_clearance(smooth, obstacles) >= 2.0 - 1e-6
    headings = np.arctan2(*np.diff(smooth, axis=0).T[::-1])
    turns = np.abs(np.angle(np.exp(1j * np.diff(headings))))
    assert np.max(turns) <= np.radians(10.0) + 1e-9
