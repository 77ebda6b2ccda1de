"""Clearance geometry: points and segments against circles, walls and polygons (2-D and 3-D)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.geometry import (
    ObstacleSet,
    distance_to_obstacles,
    lengths,
    obstacle_clearance,
    point_segment_distance,
    point_segment_distance_pairs,
    segment_clear,
    segment_segment_distance,
    segment_segment_distance_pairs,
    segments_clearance,
)
from protocols.world import Circle, Polygon, Segment

CIRCLE = Circle(center_m=(0.0, 0.0), radius_m=1.0)
WALL = Segment(start_m=(5.0, -1.0), end_m=(5.0, 1.0), thickness_m=0.2)
SQUARE = Polygon(vertices_m=[(10.0, 0.0), (12.0, 0.0), (12.0, 2.0), (10.0, 2.0)], height_m=3.0)
# An L shape (concave), clockwise on purpose.
ELL = Polygon(vertices_m=[(20.0, 0.0), (20.0, 4.0), (22.0, 4.0), (22.0, 2.0), (24.0, 2.0), (24.0, 0.0)])
OBSTACLES = [CIRCLE, WALL, SQUARE, ELL]


@pytest.mark.parametrize(
    ("point", "obstacle", "expected"),
    [
        ((3.0, 0.0), CIRCLE, 2.0),
        ((0.0, 0.5), CIRCLE, -0.5),
        ((4.0, 0.0), WALL, 0.9),
        ((5.0, 3.0), WALL, 1.9),  # beyond the end: distance to the end point, less half the width
        ((5.0, 0.5), WALL, -0.1),
        ((11.0, 1.0), SQUARE, -1.0),
        ((13.0, 1.0), SQUARE, 1.0),
        ((13.0, 3.0), SQUARE, np.sqrt(2.0)),
        ((23.0, 3.0), ELL, 1.0),  # in the notch: outside
        ((21.0, 3.0), ELL, -1.0),
        ((23.0, 1.0), ELL, -1.0),
    ],
)
def test_signed_point_clearance(point: tuple[float, float], obstacle, expected: float) -> None:
    assert obstacle_clearance(np.array([point]), [obstacle])[0, 0] == pytest.approx(expected)


def test_clearance_matrix_is_ordered_like_the_obstacle_set() -> None:
    points = np.array([[3.0, 0.0], [11.0, 1.0]])
    clearance = obstacle_clearance(points, OBSTACLES)
    assert clearance.shape == (2, 4)
    np.testing.assert_allclose(clearance, obstacle_clearance(points, ObstacleSet.from_obstacles(OBSTACLES)))
    np.testing.assert_allclose(distance_to_obstacles(points, OBSTACLES), clearance.min(axis=1))


def test_points_above_an_obstacle_with_a_height_are_clear_of_it() -> None:
    points = np.array([[11.0, 1.0, 5.0], [11.0, 1.0, 2.0], [13.0, 1.0, 4.0], [13.0, 1.0, 1.0]])
    clearance = obstacle_clearance(points, [SQUARE])[:, 0]
    np.testing.assert_allclose(clearance, [2.0, -1.0, np.sqrt(2.0), 1.0])
    # Unbounded obstacles ignore the altitude.
    assert obstacle_clearance(np.array([[3.0, 0.0, 100.0]]), [CIRCLE])[0, 0] == pytest.approx(2.0)


def test_no_obstacles_means_infinite_clearance() -> None:
    assert distance_to_obstacles(np.zeros((3, 2)), []).tolist() == [np.inf] * 3
    assert segment_clear((0, 0), (10, 10), [])


@pytest.mark.parametrize(
    ("a", "b", "margin", "clear"),
    [
        ((-5.0, 2.0), (30.0, 2.5), 0.0, False),  # grazes the square's top edge and the ELL
        ((-5.0, 5.0), (30.0, 5.0), 0.5, True),
        ((-5.0, 1.5), (-5.0, 8.0), 0.0, True),
        ((-3.0, 1.5), (3.0, 1.5), 0.0, True),  # passes 0.5 m above the circle
        ((-3.0, 1.5), (3.0, 1.5), 0.6, False),  # ... not with a 0.6 m sweep
        ((4.0, -5.0), (6.0, 5.0), 0.0, False),  # crosses the wall
        ((10.5, 0.5), (11.5, 1.5), 0.0, False),  # entirely inside the square
        ((22.5, 2.5), (23.5, 3.5), 0.0, True),  # inside the L's notch
        ((22.5, 2.5), (23.5, 3.5), 0.6, False),
    ],
)
def test_segment_clear(a, b, margin: float, clear: bool) -> None:
    assert segment_clear(a, b, OBSTACLES, margin) is clear


def test_segments_over_low_obstacles_are_clear_at_altitude() -> None:
    a, b = (9.0, 1.0), (13.0, 1.0)
    assert not segment_clear(a, b, [SQUARE])
    assert segment_clear(a, b, [SQUARE], altitude_m=3.5)
    tall = CIRCLE.model_copy(update={"center_m": (11.0, 5.0)})  # unbounded, 3 m from the segment
    assert segment_clear(a, b, [SQUARE, tall], altitude_m=3.5)
    assert not segment_clear(a, b, [SQUARE, tall], margin=3.5, altitude_m=3.5)


coordinate = st.floats(min_value=-10.0, max_value=30.0, allow_nan=False)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.tuples(coordinate, coordinate), st.tuples(coordinate, coordinate))
def test_segment_clearance_is_the_least_clearance_along_the_segment(a, b) -> None:
    """For circles and walls the segment clearance equals the minimum over points of the segment."""
    samples = np.linspace(0.0, 1.0, 4001)[:, None]
    points = np.asarray(a) + samples * (np.asarray(b) - np.asarray(a))
    for obstacle in (CIRCLE, WALL):
        dense = obstacle_clearance(points, [obstacle])[:, 0].min()
        exact = segments_clearance(np.array([a]), np.array([b]), [obstacle])[0]
        assert exact <= dense + 1e-9
        assert dense - exact < 0.02  # the dense sampling is at most this coarse
    # Polygons: the sign is right (<= 0 exactly when some point of the segment is inside or on it).
    for polygon in (SQUARE, ELL):
        touches = obstacle_clearance(points, [polygon])[:, 0].min() <= 0.0
        exact = segments_clearance(np.array([a]), np.array([b]), [polygon])[0]
        if touches:
            assert exact <= 0.01
        else:
            assert exact > 0.0


def test_segments_clearance_is_vectorised_over_segments() -> None:
    starts = np.array([[-5.0, 5.0], [4.0, -5.0], [9.0, 1.0]])
    ends = np.array([[30.0, 5.0], [6.0, 5.0], [13.0, 1.0]])
    result = segments_clearance(starts, ends, OBSTACLES)
    assert result.shape == (3,)
    for k in range(3):
        assert result[k] == pytest.approx(
            segments_clearance(starts[k : k + 1], ends[k : k + 1], OBSTACLES)[0]
        )
    assert result[0] == pytest.approx(1.0)  # the ELL's top at y = 4


@pytest.mark.parametrize("seed", range(4))
def test_pair_distances_are_the_broadcast_entries_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a0 = rng.uniform(-50.0, 50.0, (60, 2))
    a1 = a0 + rng.uniform(-5.0, 5.0, (60, 2))
    a1[:3] = a0[:3]  # point-like segments
    b0 = rng.uniform(-50.0, 50.0, (25, 2))
    b1 = b0 + rng.uniform(-30.0, 30.0, (25, 2))
    rows, cols = np.nonzero(rng.random((60, 25)) < 0.4)
    np.testing.assert_array_equal(
        point_segment_distance_pairs(a0[rows], b0[cols], b1[cols]),
        point_segment_distance(a0, b0, b1)[rows, cols],
    )
    np.testing.assert_array_equal(
        segment_segment_distance_pairs(a0[rows], a1[rows], b0[cols], b1[cols]),
        segment_segment_distance(a0, a1, b0, b1)[rows, cols],
    )


def test_lengths_are_numpy_norms_bit_for_bit() -> None:
    rng = np.random.default_rng(5)
    vectors = rng.normal(size=(400, 3, 2)) * 10.0 ** rng.uniform(-6, 4, size=(400, 3, 1))
    assert np.array_equal(lengths(vectors), np.linalg.norm(vectors, axis=-1))
    steps = np.diff(vectors, axis=0)  # not contiguous in the last axis's neighbours
    assert np.array_equal(lengths(steps), np.linalg.norm(steps, axis=-1))
