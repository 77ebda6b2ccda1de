"""Formation generators: shapes, spacing, heading, and the paper's offsets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols import formations

KINDS = ("diamond", "line", "abreast", "v", "grid")


def test_diamond_reproduces_the_paper_s1_offsets() -> None:
    # Leader, back-left, back-right, back; heading north as the S1 swarm flies.
    offsets = formations.generate("diamond", 4, 2.0, heading_rad=math.pi / 2)
    np.testing.assert_array_equal(offsets, [[0, 0, 0], [-2, -2, 0], [2, -2, 0], [0, -4, 0]])


def test_diamond_reproduces_the_paper_s3_start() -> None:
    # S3 case 1: F1 (50, 65) leads south; F2 (60, 75), F4 (40, 75), F3 (50, 85).
    offsets = formations.generate("diamond", 4, 10.0, heading_rad=-math.pi / 2)
    starts = offsets[:, :2] + [50.0, 65.0]
    np.testing.assert_array_equal(starts, [[50, 65], [60, 75], [40, 75], [50, 85]])


@pytest.mark.parametrize(
    ("kind", "expected"),
    [
        ("line", [[0, 0], [-1, 0], [-2, 0], [-3, 0]]),
        ("abreast", [[0, 0], [0, 1], [0, -1], [0, 2]]),
        ("v", [[0, 0], [-1, 1], [-1, -1], [-2, 2]]),
        ("grid", [[0, 0], [0, -1], [-1, 0], [-1, -1]]),
        ("diamond", [[0, 0], [-1, 1], [-1, -1], [-2, 0]]),
    ],
)
def test_shapes_in_the_formation_frame(kind: formations.FormationKind, expected: list[list[float]]) -> None:
    offsets = formations.generate(kind, 4, 1.0)
    np.testing.assert_array_equal(offsets[:, :2], expected)
    np.testing.assert_array_equal(offsets[:, 2], 0.0)


def test_grid_columns() -> None:
    offsets = formations.generate("grid", 6, 2.0, columns=3)
    np.testing.assert_array_equal(offsets[:, :2], [[0, 0], [0, -2], [0, -4], [-2, 0], [-2, -2], [-2, -4]])


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(
    st.sampled_from(KINDS),
    st.integers(1, 40),
    st.floats(0.5, 20.0),
    st.floats(-math.pi, math.pi),
)
def test_every_generator_gives_distinct_slots_spacing_apart(
    kind: formations.FormationKind, n: int, spacing: float, heading: float
) -> None:
    offsets = formations.generate(kind, n, spacing, heading_rad=heading)
    assert offsets.shape == (n, 3)
    np.testing.assert_array_equal(offsets[0], 0.0)
    if n > 1:
        gaps = np.linalg.norm(offsets[:, None, :] - offsets[None, :, :], axis=-1)
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= spacing - 1e-8  # offsets are rounded to the nanometre
    # A heading turns the pattern rigidly: the distances to the leader do not change.
    unturned = formations.generate(kind, n, spacing)
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), np.linalg.norm(unturned, axis=1), atol=1e-8)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "line", "n": 0, "spacing_m": 1.0}, "at least one"),
        ({"kind": "line", "n": 3, "spacing_m": 0.0}, "positive"),
        ({"kind": "line", "n": 3, "spacing_m": float("nan")}, "positive"),
        ({"kind": "v", "n": 3, "spacing_m": 1.0, "columns": 2}, "grid formations only"),
        ({"kind": "star", "n": 3, "spacing_m": 1.0}, "unknown formation kind"),
    ],
)
def test_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        formations.generate(**kwargs)
