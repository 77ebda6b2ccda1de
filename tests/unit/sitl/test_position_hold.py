"""The onboard position hold's integral (``sitl.core.position_hold``) in wind, through Fleet.

Without it the hold settled 0.32 m downwind in a steady 3 m/s wind (``(c/m) w`` = 1.15 m/s² paid by
1.2 · 3.0 of the proportional cascade). The anti-windup cases: armed on the ground in the wind,
a take-off, a wind too strong for the tilt limit, the switch from offboard flight to a hold.
"""

from __future__ import annotations

import numpy as np
import pytest

from protocols.mavlink_profile import CopterMode
from protocols.world import Gust, Wind, World
from sitl.core import SimParams
from tests.unit.sitl.conftest import fly, hover_fraction, make_fleet, offboard

STEADY = World(wind=Wind(constant_mps=(3.0, 0.0, 0.0)))


def _take_off(world: World, wait_on_ground_s: float = 0.0):
    fleet = make_fleet(world=world)
    assert fleet.set_mode(0, CopterMode.GUIDED).accepted
    assert fleet.arm(0).accepted
    fly(fleet, wait_on_ground_s)
    assert fleet.takeoff(0, 5.0).accepted
    return fleet


def test_the_hold_has_no_steady_offset_in_a_3_mps_wind() -> None:
    """Measured: 0.073 m after 5 s, 0.014 m after 10 s, below 1 mm after 20 s."""
    fleet = _take_off(STEADY)
    fly(fleet, 20.0)
    assert np.linalg.norm(fleet.telemetry().pos_enu_m[0] - [0.0, 0.0, 5.0]) <= 0.01


def test_waiting_armed_on_the_ground_in_wind_does_not_wind_it_up() -> None:
    """Ten seconds armed on the ground, then the take-off: the same excursion from where it lifted
    off as without the wait (the wind slides the idle vehicle 1 cm on the ground meanwhile)."""
    tracks = []
    for wait_s in (0.0, 10.0):
        fleet = _take_off(STEADY, wait_s)
        start = fleet.telemetry().pos_enu_m[0].copy()
        track = []
        for _ in range(400):
            fly(fleet, 0.02)
            track.append(fleet.telemetry().pos_enu_m[0] - start)
        tracks.append(np.array(track))
    np.testing.assert_allclose(tracks[1], tracks[0], atol=0.02)
    assert np.abs(tracks[0][:, 0]).max() <= 0.3  # measured 0.24 m, while the integral learns the wind


def test_a_wind_beyond_the_tilt_limit_does_not_wind_it_up() -> None:
    """A 4 s gust of 16 m/s (more than the 30° tilt holds: 6.2 m/s² of drag against 5.7) then calm:
    back on the target without overshooting it upwind, as an integral wound up while the tilt limit
    cut the command would make it."""
    storm = World(wind=Wind(gusts=[Gust(start_s=12.0, end_s=16.0, peak_mps=(16.0, 0.0, 0.0), shape="step")]))
    fleet = _take_off(storm)
    fly(fleet, 16.0)  # blown downwind in the gust, and calm again from 16 s
    track = []
    for _ in range(1000):
        fly(fleet, 0.02)
        track.append(fleet.telemetry().pos_enu_m[0].copy())
    track = np.array(track)
    assert np.linalg.norm(track[-1] - [0.0, 0.0, 5.0]) <= 0.3
    assert track[:, 0].min() >= -0.1  # measured: blown 5.9 m, back with no overshoot (min x 0.000)


def test_a_hold_after_offboard_flight_begins_from_no_integral() -> None:
    """Setpoints stop: the failsafe hold keeps the vehicle where it was within 5 cm in calm air."""
    params = SimParams(failsafe={"setpoint_timeout_s": 0.5, "land_after_s": 30.0})
    fleet = make_fleet(params=params, positions=[(0.0, 0.0, 6.0)])
    offboard(fleet)
    fly(fleet, 3.0, lambda f: (np.zeros(3), hover_fraction(params)))
    held_at = fleet.telemetry().pos_enu_m[0].copy()
    fly(fleet, 10.0)
    assert fleet.telemetry().pos_enu_m[0] == pytest.approx(held_at, abs=0.05)
