"""The onboard backstepping attitude loop (Eq. 23): settling, the designed error dynamics, yaw wrap."""

from __future__ import annotations

import numpy as np
import pytest

from protocols.world import World
from sitl.core import Fleet, SimParams
from sitl.core.dynamics import PITCH, ROLL, YAW, YAW_RATE
from tests.unit.sitl.conftest import hover_fraction, make_fleet, offboard

STEP_US = 2000


def _step_response(
    fleet: Fleet, setpoint: np.ndarray, row: int, seconds: float
) -> tuple[np.ndarray, np.ndarray]:
    thrust = hover_fraction(fleet.params)
    times, values = [], []
    for _ in range(round(seconds * 1e6 / STEP_US)):
        fleet.set_attitude_target(0, setpoint, thrust)
        fleet.step(STEP_US)
        times.append(fleet.time_us * 1e-6)
        values.append(fleet.true_state()[row, 0])
    return np.array(times) - times[0] + STEP_US * 1e-6, np.array(values)


def _settling_time(times: np.ndarray, values: np.ndarray, target: float, band: float = 0.02) -> float:
    outside = np.flatnonzero(np.abs(values - target) > band * abs(target))
    return 0.0 if outside.size == 0 else float(times[outside[-1]] + STEP_US * 1e-6)


def _airborne() -> Fleet:
    fleet = make_fleet(positions=[(0.0, 0.0, 20.0)])
    offboard(fleet)
    fleet.step(STEP_US)
    return fleet


@pytest.mark.parametrize(("axis", "row"), [(0, ROLL), (1, PITCH)])
def test_roll_and_pitch_steps_settle_within_0_4_s(axis: int, row: int) -> None:
    """A 0.2 rad step settles to within 2 % in 0.388 s (measured; k = 15 gives ζ ≈ 1, ωn ≈ 15 rad/s)."""
    fleet = _airborne()
    setpoint = np.zeros(3)
    setpoint[axis] = 0.2
    times, values = _step_response(fleet, setpoint, row, 1.0)
    assert _settling_time(times, values, 0.2) <= 0.40
    assert values.max() <= 0.2 * 1.01  # no overshoot to speak of


def test_yaw_step_settles_within_0_75_s() -> None:
    """A 0.5 rad yaw step settles to within 2 % in 0.714 s (measured; k5 = k6 = 8)."""
    fleet = _airborne()
    times, values = _step_response(fleet, np.array([0.0, 0.0, 0.5]), YAW, 1.5)
    assert _settling_time(times, values, 0.5) <= 0.75
    assert values.max() <= 0.5 * 1.01


def test_roll_follows_the_designed_error_dynamics() -> None:
    """With the coupling cancelled, e obeys ë + (k1 + k2) ė + (k1 k2 + 1) e = 0 from e(0) = 0.2, ė(0) = 0."""
    params = SimParams()
    k1, k2 = params.autopilot.k1, params.autopilot.k2
    fleet = _airborne()
    times, values = _step_response(fleet, np.array([0.2, 0.0, 0.0]), ROLL, 0.6)
    roots = np.roots([1.0, k1 + k2, k1 * k2 + 1.0])
    # e(t) = c1 e^{r1 t} + c2 e^{r2 t} with e(0) = 0.2 and ė(0) = 0 (the vehicle starts at rest).
    c = np.linalg.solve(np.array([[1.0, 1.0], roots]), np.array([0.2, 0.0]))
    expected = 0.2 - np.real(c[0] * np.exp(roots[0] * times) + c[1] * np.exp(roots[1] * times))
    np.testing.assert_allclose(values, expected, atol=2e-3)


def test_yaw_turns_the_short_way_across_the_wrap() -> None:
    start = np.pi - 0.1
    fleet = Fleet(
        1,
        SimParams(),
        World(),
        np.random.default_rng(0),
        initial_pos_enu_m=[(0, 0, 20)],
        initial_yaw_rad=[start],
    )
    offboard(fleet)
    fleet.set_attitude_target(0, np.array([0.0, 0.0, -np.pi + 0.1]), hover_fraction(fleet.params))
    fleet.step(20 * STEP_US)
    assert fleet.true_state()[YAW_RATE, 0] > 0.0  # increasing through +π, not back through 0
    for _ in range(50):
        fleet.set_attitude_target(0, np.array([0.0, 0.0, -np.pi + 0.1]), None)
        fleet.step(10 * STEP_US)
    assert fleet.true_state()[YAW, 0] == pytest.approx(np.pi + 0.1, abs=0.01)  # the state counts on
    assert fleet.telemetry().euler_rad[0, 2] == pytest.approx(-np.pi + 0.1, abs=0.01)  # reported wrapped
