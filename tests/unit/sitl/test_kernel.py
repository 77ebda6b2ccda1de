"""The compiled physics step agrees with the numpy reference implementation, events included."""

from __future__ import annotations

import numpy as np
import pytest

from protocols.mavlink_profile import CopterMode
from protocols.world import Circle, Gust, Turbulence, Wind, World
from sitl.core import Fleet, SimParams
from tests.unit.sitl.conftest import CONTROL_PERIOD_US, hover_fraction

TOLERANCE_M = 1e-12  # on every state component (m, m/s, rad, rad/s): rounding only


def _pair(count: int, params: SimParams, world: World, positions: list[tuple[float, float, float]]):
    return [
        Fleet(
            count, params, world, np.random.default_rng(3), initial_pos_enu_m=positions, numpy_reference=ref
        )
        for ref in (False, True)
    ]


def _fly_both(fleets: list[Fleet], seconds: float, command) -> list[list]:
    """Fly both fleets with the same commands; assert they agree after every control period."""
    events: list[list] = [[], []]
    for period in range(round(seconds * 1e6 / CONTROL_PERIOD_US)):
        for fleet, log in zip(fleets, events, strict=True):
            command(fleet, period)
            log.extend(fleet.step(CONTROL_PERIOD_US))
        compiled, reference = fleets
        np.testing.assert_allclose(compiled.true_state(), reference.true_state(), rtol=0, atol=TOLERANCE_M)
        assert compiled.time_us == reference.time_us
    return events


def _weave(fleet: Fleet, period: int) -> None:
    """Every vehicle offboard, a different rolling and pitching setpoint each."""
    t = period * CONTROL_PERIOD_US * 1e-6
    for i in range(fleet.count):
        euler = np.array([0.15 * np.sin(2.0 * t + i), 0.1 * np.cos(1.5 * t + 0.5 * i), 0.3 * i])
        fleet.set_attitude_target(i, euler, hover_fraction(fleet.params) * (1.05 + 0.05 * np.sin(t)))


def _arm_offboard(fleet: Fleet) -> None:
    for i in range(fleet.count):
        assert fleet.set_mode(i, CopterMode.GUIDED).accepted
        assert fleet.arm(i).accepted


@pytest.mark.parametrize("per_vehicle", [True, False])  # False: a shared field, wind depends on position
def test_turbulent_gusty_flight_with_motor_lag_agrees_with_the_reference(per_vehicle: bool) -> None:
    params = SimParams(vehicle={"motor_tau_s": 0.03})
    world = World(
        wind=Wind(
            constant_mps=(1.0, -0.5, 0.0),
            gusts=[Gust(start_s=0.5, end_s=2.0, peak_mps=(1.0, 1.0, -1.0))],
            turbulence=Turbulence(intensity_mps=(0.8, 0.8, 0.3), per_vehicle=per_vehicle),
        )
    )
    fleets = _pair(4, params, world, [(0.0, 0.0, 5.0), (4.0, 0.0, 5.0), (8.0, 0.0, 5.0), (12.0, 0.0, 5.0)])
    for fleet in fleets:
        _arm_offboard(fleet)
    _fly_both(fleets, 3.0, _weave)
    assert np.ptp(fleets[0].true_state()[6]) > 0.0  # it really flew


def test_crashes_landings_and_failsafes_in_constant_wind_happen_at_the_same_step() -> None:
    # Vehicle 1 flies into a pole, vehicles 2 and 3 into each other, vehicle 4 is put in LAND and
    # touches down, vehicle 5 stops receiving setpoints (failsafe hold, then land).
    world = World(
        wind=Wind(constant_mps=(0.5, 0.2, 0.0)), obstacles=[Circle(center_m=(1.5, 0.0), radius_m=0.3)]
    )
    start = [(0.0, 0.0, 2.0), (0.0, 6.0, 2.0), (1.2, 6.0, 2.0), (0.0, 12.0, 1.0), (6.0, 12.0, 2.0)]
    fleets = _pair(5, SimParams(), world, start)
    hover = hover_fraction(SimParams())

    def command(fleet: Fleet, period: int) -> None:
        if period == 0:
            _arm_offboard(fleet)
        if period == 20:
            assert fleet.set_mode(3, CopterMode.LAND).accepted
        toward = {0: (0.0, 0.15), 1: (0.0, 0.15), 2: (0.0, -0.15)}  # (roll, pitch); pitch > 0 flies +x
        for i in range(fleet.count):
            if i in toward and period < 100:
                fleet.set_attitude_target(i, np.array([*toward[i], 0.0]), hover)
            elif (i == 3 and period < 20) or (i == 4 and period < 10):
                fleet.set_attitude_target(i, np.zeros(3), hover)

    compiled, reference = _fly_both(fleets, 8.0, command)
    assert [(e.index, e.kind, e.t_us, e.text) for e in compiled] == [
        (e.index, e.kind, e.t_us, e.text) for e in reference
    ]
    kinds = {(e.index, e.kind.name) for e in compiled}
    assert {(0, "CRASH"), (1, "CRASH"), (2, "CRASH"), (3, "LANDED"), (4, "FAILSAFE")} <= kinds
