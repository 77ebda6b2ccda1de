"""The mixer inverts Eq. 12 where the motors can follow, and saturates where they cannot."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl.core.dynamics import ModelConstants, rotor_forces
from sitl.core.mixer import Mixer
from sitl.core.params import VehicleParams

VEHICLE = VehicleParams()
CONSTANTS = ModelConstants.from_params(VEHICLE)
MAX_SQ = VEHICLE.omega_max_rad_s**2

squared_speed = st.floats(min_value=0.0, max_value=MAX_SQ, allow_nan=False)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    st.lists(st.tuples(squared_speed, squared_speed, squared_speed, squared_speed), min_size=1, max_size=8)
)
def test_mixer_inverts_eq12_where_not_saturated(rotor_sq: list[tuple[float, float, float, float]]) -> None:
    w_sq = np.array(rotor_sq, dtype=float).T
    forces = CONSTANTS.mix @ w_sq
    mixed = Mixer(VEHICLE, CONSTANTS, 0.002).rotor_speed_sq(forces)
    np.testing.assert_allclose(mixed, w_sq, atol=1e-6 * MAX_SQ)
    np.testing.assert_allclose(rotor_forces(np.sqrt(mixed), CONSTANTS), forces, atol=1e-9)


def test_mixer_saturates_at_the_rotor_limits() -> None:
    mixer = Mixer(VEHICLE, CONSTANTS, 0.002)
    too_much = np.array([[2.0 * VEHICLE.max_thrust_n], [0.0], [0.0], [0.0]])
    np.testing.assert_allclose(mixer.rotor_speed_sq(too_much), MAX_SQ)
    negative = np.array([[-1.0], [0.0], [0.0], [0.0]])
    np.testing.assert_array_equal(mixer.rotor_speed_sq(negative), 0.0)
    # A roll demand beyond what hover thrust leaves: two rotors clip at 0, two at most at ω_max².
    hover_thrust = VEHICLE.mass_kg * VEHICLE.gravity_mps2
    huge_roll = np.array([[hover_thrust], [10.0], [0.0], [0.0]])
    result = mixer.rotor_speed_sq(huge_roll)[:, 0]
    assert result[1] == 0.0 and result[2] == 0.0
    assert 0.0 < result[0] <= MAX_SQ and result[0] == pytest.approx(result[3])


def test_motor_lag_follows_the_command_with_the_first_order_factor() -> None:
    tau, dt = 0.05, 0.002
    vehicle = VehicleParams(motor_tau_s=tau)
    mixer = Mixer(vehicle, ModelConstants.from_params(vehicle), dt)
    speeds = np.zeros((4, 1))
    command = CONSTANTS.mix @ np.full((4, 1), 400.0)  # every rotor at 20 rad/s
    mixer.update(speeds, command)
    np.testing.assert_allclose(speeds, 20.0 * (1.0 - math.exp(-dt / tau)))
    for _ in range(2000):
        mixer.update(speeds, command)
    np.testing.assert_allclose(speeds, 20.0)


def test_without_lag_the_rotors_take_the_command_at_once() -> None:
    mixer = Mixer(VEHICLE, CONSTANTS, 0.002)
    speeds = np.zeros((4, 2))
    mixer.update(speeds, CONSTANTS.mix @ np.full((4, 2), 400.0))
    np.testing.assert_allclose(speeds, 20.0)
