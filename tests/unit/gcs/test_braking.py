"""The braking reference: continuous with the reference it stops, at rest after, within its deceleration."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.core.braking import BrakingReference
from gcs.core.reference import ReferenceSample


def _moving() -> ReferenceSample:
    return ReferenceSample(np.array([1.0, 2.0, 10.0]), np.array([0.0, 0.5, -0.2]), np.array([0.0, 0.1, 0.0]))


def test_starts_where_the_reference_was_with_its_velocity_and_ends_at_rest() -> None:
    braking = BrakingReference.from_sample(_moving(), t0_s=20.0, max_decel_mps2=1.0)
    start = braking.sample(20.0)
    np.testing.assert_allclose(start.pos_enu_m, [1.0, 2.0, 10.0])
    np.testing.assert_allclose(start.vel_enu_mps, [0.0, 0.5, -0.2])
    np.testing.assert_allclose(start.acc_enu_mps2, 0.0, atol=1e-12)
    end = braking.sample(20.0 + braking.duration_s + 1.0)
    np.testing.assert_allclose(end.vel_enu_mps, 0.0)
    np.testing.assert_allclose(end.pos_enu_m, braking.rest_pos_enu_m)
    speed = np.hypot(0.5, 0.2)
    assert np.linalg.norm(braking.rest_pos_enu_m - start.pos_enu_m) == pytest.approx(
        0.5 * speed * braking.duration_s
    )


def test_velocity_and_acceleration_are_the_derivatives_and_stay_within_the_deceleration() -> None:
    braking = BrakingReference.from_sample(_moving(), t0_s=0.0, max_decel_mps2=0.8)
    t = np.linspace(0.0, braking.duration_s, 401)
    samples = [braking.sample(float(s)) for s in t]
    pos = np.array([s.pos_enu_m for s in samples])
    vel = np.array([s.vel_enu_mps for s in samples])
    acc = np.array([s.acc_enu_mps2 for s in samples])
    np.testing.assert_allclose(np.gradient(pos, t, axis=0)[1:-1], vel[1:-1], atol=1e-4)
    np.testing.assert_allclose(np.gradient(vel, t, axis=0)[1:-1], acc[1:-1], atol=1e-3)
    peak = np.linalg.norm(acc, axis=1).max()
    assert peak == pytest.approx(0.8, rel=1e-3)
    np.testing.assert_allclose(braking.sample(braking.duration_s).vel_enu_mps, 0.0, atol=1e-12)


def test_a_reference_at_rest_stays_where_it_is() -> None:
    still = ReferenceSample(np.array([3.0, 4.0, 5.0]), np.zeros(3), np.zeros(3))
    braking = BrakingReference.from_sample(still, t0_s=1.0, max_decel_mps2=1.0)
    assert braking.duration_s == 0.0
    np.testing.assert_allclose(braking.sample(7.0).pos_enu_m, [3.0, 4.0, 5.0])


def test_a_deceleration_that_is_not_positive_is_refused() -> None:
    with pytest.raises(ValueError, match="max_decel_mps2"):
        BrakingReference.from_sample(_moving(), t0_s=0.0, max_decel_mps2=0.0)
