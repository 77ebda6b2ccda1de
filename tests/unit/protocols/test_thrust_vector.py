"""The acceleration ↔ attitude/thrust map: exact inverse inside the limits, honest limiting outside."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocols.thrust_vector import (
    ThrustLimits,
    acceleration_from_attitude,
    attitude_from_acceleration,
)

LIMITS = ThrustLimits(mass_kg=0.26, max_thrust_n=7.65, max_tilt_rad=np.deg2rad(35.0))
finite = st.floats(-4.0, 4.0, allow_nan=False)


@given(ax=finite, ay=finite, az=st.floats(-5.0, 5.0), yaw=st.floats(-np.pi, np.pi))
def test_inverse_within_limits(ax: float, ay: float, az: float, yaw: float) -> None:
    acc = np.array([ax, ay, az])
    force = LIMITS.mass_kg * (acc + np.array([0.0, 0.0, LIMITS.gravity_mps2]))
    tilt = np.arctan2(np.hypot(force[0], force[1]), force[2])
    inside = (
        force[2] > LIMITS.min_thrust_fraction * LIMITS.mass_kg * LIMITS.gravity_mps2
        and tilt < LIMITS.max_tilt_rad
        and np.linalg.norm(force) < LIMITS.max_thrust_n
    )
    euler, thrust = attitude_from_acceleration(acc, yaw, LIMITS)
    assert euler[2] == pytest.approx(yaw)
    if inside:
        np.testing.assert_allclose(acceleration_from_attitude(euler, thrust, LIMITS.mass_kg), acc, atol=1e-9)


def test_hover_is_level_at_weight() -> None:
    euler, thrust = attitude_from_acceleration(np.zeros(3), 0.3, LIMITS)
    np.testing.assert_allclose(euler, [0.0, 0.0, 0.3], atol=1e-12)
    assert thrust == pytest.approx(LIMITS.mass_kg * LIMITS.gravity_mps2)


def test_positive_pitch_accelerates_east_at_zero_yaw() -> None:
    euler, _ = attitude_from_acceleration(np.array([1.0, 0.0, 0.0]), 0.0, LIMITS)
    assert euler[1] > 0.0 and abs(euler[0]) < 1e-12


def test_tilt_is_limited_and_altitude_kept() -> None:
    euler, thrust = attitude_from_acceleration(np.array([50.0, -30.0, 0.0]), 0.0, LIMITS)
    axis_tilt = np.arccos(np.cos(euler[0]) * np.cos(euler[1]))
    assert axis_tilt == pytest.approx(LIMITS.max_tilt_rad)
    acc = acceleration_from_attitude(euler, thrust, LIMITS.mass_kg)
    assert acc[2] == pytest.approx(0.0, abs=1e-9)


def test_downward_demand_keeps_minimum_thrust() -> None:
    _, thrust = attitude_from_acceleration(np.array([0.0, 0.0, -30.0]), 0.0, LIMITS)
    assert thrust == pytest.approx(LIMITS.min_thrust_fraction * LIMITS.mass_kg * LIMITS.gravity_mps2)


def test_vectorised_over_vehicles() -> None:
    acc = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.5]])
    euler, thrust = attitude_from_acceleration(acc, np.zeros(3), LIMITS)
    assert euler.shape == (3, 3) and thrust.shape == (3,)
    np.testing.assert_allclose(acceleration_from_attitude(euler, thrust, LIMITS.mass_kg), acc, atol=1e-9)


@given(
    ax=st.floats(-30.0, 30.0),
    ay=st.floats(-30.0, 30.0),
    az=st.floats(-30.0, 30.0),
    yaw=st.floats(-np.pi, np.pi),
)
def test_one_vector_with_math_agrees_with_the_vectorised_form(
    ax: float, ay: float, az: float, yaw: float
) -> None:
    """One vehicle takes the float path, a swarm the numpy one: the same closed form, limits included."""
    euler_one, thrust_one = attitude_from_acceleration(np.array([ax, ay, az]), yaw, LIMITS)
    euler_many, thrust_many = attitude_from_acceleration(
        np.array([[ax, ay, az]] * 2), np.full(2, yaw), LIMITS
    )
    np.testing.assert_allclose(euler_one, euler_many[0], rtol=0.0, atol=1e-12)
    assert thrust_one == pytest.approx(thrust_many[0], rel=1e-12)
    acc_one = acceleration_from_attitude(euler_one, thrust_one, LIMITS.mass_kg)
    acc_many = acceleration_from_attitude(euler_many, thrust_many, LIMITS.mass_kg)
    np.testing.assert_allclose(acc_one, acc_many[0], rtol=0.0, atol=1e-12)
