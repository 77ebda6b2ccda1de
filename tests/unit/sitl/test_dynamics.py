"""The rigid-body model: equilibria, signs, integration order, drag and the ground plane."""

from __future__ import annotations

import numpy as np
import pytest

from sitl.core.dynamics import (
    PITCH,
    PITCH_RATE,
    ROLL,
    ROLL_RATE,
    STATE_SIZE,
    VX,
    VY,
    VZ,
    YAW,
    YAW_RATE,
    X,
    Y,
    Z,
    bare_physics_steps,
    ground_contact,
    model_derivative,
    rk4_step,
)
from sitl.core.params import VehicleParams

VEHICLE = VehicleParams()
HOVER = VEHICLE.hover_omega_rad_s


def _state(count: int = 1, **rows: float) -> np.ndarray:
    names = {
        "roll": ROLL,
        "roll_rate": ROLL_RATE,
        "pitch": PITCH,
        "pitch_rate": PITCH_RATE,
        "yaw": YAW,
        "yaw_rate": YAW_RATE,
        "x": X,
        "vx": VX,
        "y": Y,
        "vy": VY,
        "z": Z,
        "vz": VZ,
    }
    state = np.zeros((STATE_SIZE, count))
    for name, value in rows.items():
        state[names[name]] = value
    return state


def _rotors(w1: float, w2: float, w3: float, w4: float, count: int = 1) -> np.ndarray:
    return np.repeat(np.array([[w1], [w2], [w3], [w4]]), count, axis=1)


def _no_wind(count: int = 1) -> np.ndarray:
    return np.zeros((3, count))


def test_hover_equilibrium_holds() -> None:
    state = _state(3, z=10.0, yaw=0.7, x=2.0)
    final = bare_physics_steps(
        state, _rotors(HOVER, HOVER, HOVER, HOVER, 3), _no_wind(3), VEHICLE, dt_s=0.002, steps=1000
    )
    np.testing.assert_allclose(final, state, atol=1e-9)


def test_free_fall_matches_gravity() -> None:
    vehicle = VehicleParams(drag_n_per_mps=(0.0, 0.0, 0.0))
    state = _state(z=100.0)
    final = bare_physics_steps(state, _rotors(0, 0, 0, 0), _no_wind(), vehicle, dt_s=0.002, steps=1000)
    t = 2.0
    assert final[Z, 0] == pytest.approx(100.0 - 0.5 * 9.81 * t**2, abs=1e-9)
    assert final[VZ, 0] == pytest.approx(-9.81 * t, abs=1e-9)


@pytest.mark.parametrize(
    ("rotors", "row"),
    [
        # u2 = kT(ω1² − ω2² − ω3² + ω4²) > 0 rolls positively
        ((HOVER + 1, HOVER - 1, HOVER - 1, HOVER + 1), ROLL_RATE),
        # u3 = kT(ω1² + ω2² − ω3² − ω4²) > 0 pitches positively
        ((HOVER + 1, HOVER + 1, HOVER - 1, HOVER - 1), PITCH_RATE),
        # u4 = kD(−ω1² + ω2² − ω3² + ω4²) > 0 yaws positively
        ((HOVER - 1, HOVER + 1, HOVER - 1, HOVER + 1), YAW_RATE),
    ],
)
def test_each_torque_input_rotates_the_right_way(rotors: tuple[float, ...], row: int) -> None:
    d = model_derivative(_state(z=5.0), _rotors(*rotors), _no_wind(), VEHICLE)
    angular = {ROLL_RATE: d[ROLL_RATE, 0], PITCH_RATE: d[PITCH_RATE, 0], YAW_RATE: d[YAW_RATE, 0]}
    assert angular.pop(row) > 0.0
    assert all(value == pytest.approx(0.0, abs=1e-12) for value in angular.values())


def test_positive_pitch_accelerates_along_x_and_positive_roll_along_minus_y() -> None:
    hover = _rotors(HOVER, HOVER, HOVER, HOVER)
    pitched = model_derivative(_state(pitch=0.1), hover, _no_wind(), VEHICLE)
    assert pitched[VX, 0] > 0.5
    assert pitched[VY, 0] == pytest.approx(0.0, abs=1e-12)
    rolled = model_derivative(_state(roll=0.1), hover, _no_wind(), VEHICLE)
    assert rolled[VY, 0] < -0.5
    assert rolled[VX, 0] == pytest.approx(0.0, abs=1e-12)
    # With ψ = 90° the nose points north: a positive pitch now accelerates along +y.
    turned = model_derivative(_state(pitch=0.1, yaw=np.pi / 2), hover, _no_wind(), VEHICLE)
    assert turned[VY, 0] > 0.5
    assert turned[VX, 0] == pytest.approx(0.0, abs=1e-9)


def test_rk4_error_shrinks_at_fourth_order() -> None:
    state = _state(
        roll=0.3, roll_rate=1.0, pitch=-0.2, pitch_rate=-2.0, yaw=0.5, yaw_rate=3.0, z=10.0, vx=1.0
    )
    rotors = _rotors(HOVER + 3, HOVER - 2, HOVER + 1, HOVER - 1)
    wind = np.array([[1.0], [-0.5], [0.2]])
    duration = 0.4
    reference = bare_physics_steps(state, rotors, wind, VEHICLE, dt_s=duration / 4000, steps=4000)
    errors = []
    for steps in (10, 20, 40):
        result = bare_physics_steps(state, rotors, wind, VEHICLE, dt_s=duration / steps, steps=steps)
        errors.append(np.abs(result - reference).max())
    slopes = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((slopes > 3.7) & (slopes < 4.3)), f"errors {errors}, slopes {slopes}"


def test_rk4_step_matches_bare_steps_and_leaves_its_input_alone() -> None:
    state = _state(roll=0.1, pitch_rate=0.5, z=3.0)
    before = state.copy()
    rotors = _rotors(HOVER + 1, HOVER, HOVER, HOVER)
    one = rk4_step(state, rotors, _no_wind(), VEHICLE, 0.002)
    np.testing.assert_array_equal(state, before)
    np.testing.assert_allclose(
        one, bare_physics_steps(state, rotors, _no_wind(), VEHICLE, dt_s=0.002, steps=1)
    )


def test_vehicles_are_independent_columns() -> None:
    """One (12, N) step equals N single-vehicle steps: no cross-talk between columns."""
    rng = np.random.default_rng(3)
    state = rng.normal(scale=0.3, size=(STATE_SIZE, 5))
    rotors = HOVER + rng.normal(scale=2.0, size=(4, 5))
    wind = rng.normal(size=(3, 5))
    together = rk4_step(state, rotors, wind, VEHICLE, 0.002)
    for i in range(5):
        alone = rk4_step(state[:, i : i + 1], rotors[:, i : i + 1], wind[:, i : i + 1], VEHICLE, 0.002)
        np.testing.assert_allclose(together[:, i : i + 1], alone, rtol=1e-12, atol=1e-12)


def test_drag_makes_a_level_hovering_vehicle_drift_with_a_constant_wind() -> None:
    wind = np.array([[2.0], [0.0], [0.0]])
    state = _state(z=10.0)
    final = bare_physics_steps(
        state, _rotors(HOVER, HOVER, HOVER, HOVER), wind, VEHICLE, dt_s=0.002, steps=10_000
    )
    time_constant = VEHICLE.mass_kg / VEHICLE.drag_n_per_mps[0]
    expected_speed = 2.0 * (1.0 - np.exp(-20.0 / time_constant))
    assert final[VX, 0] == pytest.approx(expected_speed, rel=1e-6)
    assert final[X, 0] > 20.0
    assert final[Z, 0] == pytest.approx(10.0, abs=1e-9)


def test_ground_contact_rests_the_vehicle_on_the_plane() -> None:
    state = _state(2, z=-0.01, vz=-1.5, roll=0.2, vx=0.4, yaw=1.0)
    state[Z, 1], state[VZ, 1] = 1.0, -1.5  # the second is still in the air
    on_ground, impact = ground_contact(state)
    np.testing.assert_array_equal(on_ground, [True, False])
    np.testing.assert_allclose(impact, [1.5, 0.0])
    assert state[Z, 0] == 0.0 and state[VZ, 0] == 0.0 and state[VX, 0] == 0.0 and state[ROLL, 0] == 0.0
    assert state[YAW, 0] == 1.0  # the heading is kept
    assert state[Z, 1] == 1.0 and state[VZ, 1] == -1.5
