"""The formation frame's heading along the leader's path (gcs.core.path_heading)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.core.path_heading import PathHeading, rotated_offsets
from gcs.core.reference import ReferenceSample


def _north_then_east(t_s: float) -> ReferenceSample:
    """Climb until 5 s, north at 1 m/s until 20 s, east at 1 m/s after, still from 35 s."""
    if t_s < 5.0 or t_s >= 35.0:
        vel = (0.0, 0.0, 0.0)
    elif t_s < 20.0:
        vel = (0.0, 1.0, 0.0)
    else:
        vel = (1.0, 0.0, 0.0)
    return ReferenceSample(np.zeros(3), np.array(vel), np.zeros(3))


def test_the_heading_follows_the_path_turning_no_faster_than_its_limit() -> None:
    heading = PathHeading(_north_then_east, 0.0, 40.0, initial_rad=0.0, max_rate_rad_s=0.2)
    assert heading.at(0.0) == pytest.approx(0.0)  # starts at the leader's yaw...
    assert heading.at(15.0) == pytest.approx(math.pi / 2)  # ...turned north during the climb
    assert heading.at(20.0 + 0.5 * (math.pi / 2) / 0.2) == pytest.approx(math.pi / 4, abs=0.02)
    assert heading.at(30.0) == pytest.approx(0.0, abs=1e-9)  # east after the corner
    assert heading.at(39.0) == pytest.approx(0.0, abs=1e-9)  # held while hovering at the end
    rate, _ = heading.rate_at(21.0)
    assert rate == pytest.approx(-0.2, abs=1e-6)


def test_a_reference_that_never_moves_keeps_the_initial_heading() -> None:
    still = PathHeading(lambda t: ReferenceSample(np.zeros(3), np.zeros(3), np.zeros(3)), 0.0, 5.0, 1.0, 0.5)
    assert still.at(2.0) == pytest.approx(1.0)


def test_rotated_offsets_and_their_derivatives() -> None:
    positions, rates, curvatures = rotated_offsets({2: (-2.0, 1.0, 0.5)}, math.pi / 2, 0.1, 0.0)
    assert positions[2] == pytest.approx((-1.0, -2.0, 0.5))  # back is south, left is west
    assert rates[2] == pytest.approx((0.2, -0.1, 0.0))  # ω ẑ × p
    assert curvatures[2] == pytest.approx((0.01, 0.02, 0.0))  # −ω² p
