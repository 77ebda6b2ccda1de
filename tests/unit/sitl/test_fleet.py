"""Fleet construction, time stepping, wind and telemetry shapes."""

from __future__ import annotations

import numpy as np
import pytest

from protocols.errors import UserError
from protocols.world import Wind, World
from sitl.core import Fleet, LandedState, SimParams
from tests.unit.sitl.conftest import fly, hover_fraction, make_fleet, offboard


def test_start_poses_come_from_the_arguments_then_the_world_then_a_grid() -> None:
    world = World(initial_positions_m=[(1.0, 2.0, 0.0), (-3.0, 0.0, 0.0)], initial_yaw_deg=[90.0, 0.0])
    from_world = Fleet(2, SimParams(), world, np.random.default_rng(0)).telemetry()
    np.testing.assert_allclose(from_world.pos_enu_m, [[1.0, 2.0, 0.0], [-3.0, 0.0, 0.0]])
    np.testing.assert_allclose(from_world.euler_rad[:, 2], [np.pi / 2, 0.0])
    given = Fleet(2, SimParams(), world, np.random.default_rng(0), initial_pos_enu_m=[(0, 0, 1), (5, 5, 1)])
    np.testing.assert_allclose(given.telemetry().pos_enu_m[:, 2], [1.0, 1.0])
    grid = make_fleet(count=5).telemetry().pos_enu_m
    assert len({tuple(p) for p in grid.tolist()}) == 5 and np.all(grid[:, 2] == 0.0)


@pytest.mark.parametrize(
    ("count", "positions", "expected"),
    [
        (0, None, "at least one vehicle"),
        (3, [(0.0, 0.0, 0.0)], "expected one"),
        (1, [(0.0, 0.0, -1.0)], "z >= 0"),
        (1, [(np.nan, 0.0, 0.0)], "finite"),
    ],
)
def test_bad_start_poses_are_user_errors(count: int, positions, expected: str) -> None:
    with pytest.raises(UserError, match=expected):
        Fleet(count, SimParams(), World(), np.random.default_rng(0), initial_pos_enu_m=positions)


def test_a_world_with_the_wrong_number_of_start_positions_is_a_user_error() -> None:
    world = World(initial_positions_m=[(0.0, 0.0, 0.0)])
    with pytest.raises(UserError, match="world initial_positions_m"):
        Fleet(2, SimParams(), world, np.random.default_rng(0))


def test_step_takes_whole_physics_steps_only() -> None:
    fleet = make_fleet()
    fleet.step(20_000)
    assert fleet.time_us == 20_000
    assert fleet.telemetry().t_us == 20_000
    with pytest.raises(ValueError, match="whole number"):
        fleet.step(1_000)
    with pytest.raises(ValueError, match="whole number"):
        fleet.step(-2_000)
    assert fleet.step(0) == []


def test_telemetry_has_one_row_per_vehicle() -> None:
    fleet = make_fleet(count=3)
    telemetry = fleet.telemetry()
    for name in ("pos_enu_m", "vel_enu_mps", "euler_rad", "euler_rates_rad_s", "wind_enu_mps"):
        assert getattr(telemetry, name).shape == (3, 3), name
    assert telemetry.rotor_speed_rad_s.shape == (3, 4)
    for name in (
        "thrust_n",
        "armed",
        "mode",
        "landed_state",
        "crashed",
        "offboard_active",
        "last_setpoint_t_us",
    ):
        assert getattr(telemetry, name).shape == (3,), name
    assert telemetry.landed_state.tolist() == [LandedState.ON_GROUND] * 3
    assert telemetry.last_setpoint_t_us.tolist() == [-1, -1, -1]


def test_a_level_vehicle_in_offboard_drifts_with_a_constant_wind_and_reports_it() -> None:
    fleet = make_fleet(world=World(wind=Wind(constant_mps=(0.0, 2.0, 0.0))), positions=[(0.0, 0.0, 10.0)])
    offboard(fleet)
    fly(fleet, 10.0, lambda f: (np.zeros(3), hover_fraction(f.params)))
    telemetry = fleet.telemetry()
    assert telemetry.vel_enu_mps[0, 1] > 1.5  # towards the wind's velocity (2 m/s north)
    assert telemetry.pos_enu_m[0, 1] > 8.0
    assert abs(telemetry.pos_enu_m[0, 0]) < 1e-6
    np.testing.assert_allclose(telemetry.wind_enu_mps[0], [0.0, 2.0, 0.0])


def test_loiter_holds_against_a_constant_wind() -> None:
    fleet = make_fleet(world=World(wind=Wind(constant_mps=(2.0, 0.0, 0.0))), positions=[(0.0, 0.0, 5.0)])
    fleet.arm(0)
    fly(fleet, 10.0)
    telemetry = fleet.telemetry()
    # A proportional hold leans into the wind and settles a little downwind (no integrator).
    assert 0.0 < telemetry.pos_enu_m[0, 0] < 0.5
    assert abs(telemetry.vel_enu_mps[0, 0]) < 0.01
    assert telemetry.euler_rad[0, 1] < 0.0  # pitched against the wind
