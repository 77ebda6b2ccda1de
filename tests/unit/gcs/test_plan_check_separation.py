"""A rollout's separations measured in blocks of pairs equal the pair-by-pair figures bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core import plan_check
from gcs.core.obstacle_field import ObstacleField
from gcs.core.topology_switch import vehicle_pairs
from protocols.world import Circle

FIELD = ObstacleField.from_obstacles([Circle(center_m=(50.0, 50.0), radius_m=1.0)])


def _pair_by_pair(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The former loop: one pair at a time, the least squared distance, then its root."""
    samples, count = positions.shape[:2]
    separation = np.full(samples, np.inf)
    moving = np.full(max(samples - 1, 0), np.inf)
    x, y = positions[..., 0], positions[..., 1]
    for i, j in zip(*vehicle_pairs(count), strict=True):
        dx, dy = x[:, i] - x[:, j], y[:, i] - y[:, j]
        squared = dx * dx + dy * dy
        separation = np.minimum(separation, squared)
        ddx, ddy = dx[1:] - dx[:-1], dy[1:] - dy[:-1]
        moved = ddx * ddx + ddy * ddy > 1e-12
        moving = np.minimum(moving, np.where(moved, np.minimum(squared[:-1], squared[1:]), np.inf))
    return np.sqrt(separation), np.sqrt(moving)


@st.composite
def _rollouts(draw: st.DrawFn) -> np.ndarray:
    samples, count = draw(st.integers(1, 12)), draw(st.integers(1, 9))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    positions = rng.uniform(-5.0, 5.0, (samples, count, 2))
    rigid = rng.random(count) < 0.5  # some vehicles keep their place between samples
    positions[:, rigid] = positions[:1, rigid]
    return positions


@settings(max_examples=60, deadline=None, derandomize=True)
@given(positions=_rollouts(), block=st.sampled_from([1, 7, plan_check._PAIR_BLOCK]))
def test_blocks_of_pairs_measure_what_pairs_one_by_one_did(positions: np.ndarray, block: int) -> None:
    with pytest.MonkeyPatch.context() as patch:  # blocks of one pair, of a few, and the default
        patch.setattr(plan_check, "_PAIR_BLOCK", block)
        found = plan_check.check_positions(positions, np.arange(len(positions), dtype=float), FIELD)
    separation, moving = _pair_by_pair(positions)
    assert np.array_equal(found.separation_m, separation)
    assert np.array_equal(found.moving_separation_m, moving)
