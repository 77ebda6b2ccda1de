"""Crashes: hard landings, obstacles and vehicle–vehicle contact, and what a crashed vehicle does."""

from __future__ import annotations

import numpy as np
import pytest

from protocols.geometry import distance_to_obstacles
from protocols.mavlink_profile import CopterMode
from protocols.world import Circle, Polygon, Segment, World
from sitl.core import EventKind, MavResult
from sitl.core.world import CollisionChecker
from tests.unit.sitl.conftest import fly, hover_fraction, make_fleet, offboard


def _crashes(events: list) -> list[tuple[int, str]]:
    return [(e.index, e.text) for e in events if e.kind is EventKind.CRASH]


def _pitch_forward(fleet) -> tuple[np.ndarray, float]:
    return np.array([0.0, 0.2, 0.0]), hover_fraction(fleet.params) / np.cos(0.2)


def test_flying_into_a_circle_obstacle_crashes_the_vehicle() -> None:
    world = World(obstacles=[Circle(center_m=(4.0, 0.0), radius_m=1.0)])
    fleet = make_fleet(world=world, positions=[(0.0, 0.0, 3.0)])
    offboard(fleet)
    events = fly(fleet, 3.0, _pitch_forward)
    assert _crashes(events) == [(0, "Crash: hit an obstacle")]
    telemetry = fleet.telemetry()
    assert telemetry.crashed[0] and not telemetry.armed[0]
    assert telemetry.rotor_speed_rad_s[0].max() == 0.0
    fly(fleet, 3.0)
    assert fleet.telemetry().pos_enu_m[0, 2] == 0.0  # fell to the ground
    assert fleet.arm(0).result is MavResult.DENIED
    assert "crashed" in fleet.arm(0).reason
    assert fleet.set_attitude_target(0, np.zeros(3), 0.5).result is MavResult.DENIED


def test_flying_over_a_low_obstacle_is_fine_but_into_a_wall_is_not() -> None:
    world = World(
        obstacles=[
            Polygon(vertices_m=[(2.0, -1.0), (3.0, -1.0), (3.0, 1.0), (2.0, 1.0)], height_m=1.0),
            Segment(start_m=(6.0, -5.0), end_m=(6.0, 5.0), thickness_m=0.2),
        ]
    )
    fleet = make_fleet(world=world, positions=[(0.0, 0.0, 3.0)])
    offboard(fleet)
    crash_x = None
    for _ in range(300):
        events = fly(fleet, 0.02, _pitch_forward)
        if events:
            assert _crashes(events) == [(0, "Crash: hit an obstacle")]
            crash_x = fleet.telemetry().pos_enu_m[0, 0]
            break
    assert crash_x is not None, "never reached the wall"
    radius = fleet.params.vehicle.radius_m
    assert 6.0 - 0.1 - radius < crash_x < 6.0 - 0.1  # touched the wall's face, not the low block


def test_two_vehicles_that_meet_both_crash_and_name_each_other() -> None:
    fleet = make_fleet(count=2, positions=[(0.0, 0.0, 3.0), (3.0, 0.0, 3.0)])
    offboard(fleet)
    events = fly(fleet, 3.0, _pitch_forward, indices=[0])
    assert sorted(_crashes(events)) == [
        (0, "Crash: collided with vehicle 2"),
        (1, "Crash: collided with vehicle 1"),
    ]


def test_vehicles_resting_close_together_on_the_ground_do_not_crash() -> None:
    fleet = make_fleet(count=2, positions=[(0.0, 0.0, 0.0), (0.3, 0.0, 0.0)])
    events = fly(fleet, 1.0)
    assert _crashes(events) == []


def test_a_hard_landing_is_a_crash_and_a_soft_drop_is_not() -> None:
    fleet = make_fleet(count=2, positions=[(0.0, 0.0, 2.0), (5.0, 0.0, 0.2)])
    events = fly(fleet, 1.5)  # disarmed: both fall, 6.2 m/s and 2 m/s at impact
    crashes = _crashes(events)
    assert len(crashes) == 1 and crashes[0][0] == 0
    speed = float(crashes[0][1].removeprefix("Crash: hit the ground at ").removesuffix(" m/s"))
    assert speed > fleet.params.vehicle.crash_speed_mps
    assert fleet.telemetry().crashed.tolist() == [True, False]
    assert fleet.set_mode(1, CopterMode.GUIDED).accepted
    assert fleet.arm(1).accepted


def _brute_force_pairs(positions: np.ndarray, airborne: np.ndarray, limit: float) -> set[tuple[int, int]]:
    offset = positions[:, :, None] - positions[:, None, :]
    distance = np.sqrt((offset**2).sum(axis=0))
    close = np.argwhere(np.triu(distance < limit, k=1))
    return {(int(i), int(j)) for i, j in close if airborne[i] or airborne[j]}


@pytest.mark.parametrize(("count", "box_m"), [(4, 0.6), (60, 4.0), (250, 8.0), (1000, 30.0)])
def test_pair_search_finds_exactly_the_close_pairs(count: int, box_m: float) -> None:
    """The distance matrix (small N) and the k-d tree (large N) find every close pair, and only those."""
    rng = np.random.default_rng(11)
    positions = rng.uniform(0.0, box_m, size=(3, count))
    airborne = rng.uniform(size=count) < 0.7
    found = CollisionChecker(World(), 0.2).vehicle_contacts(positions, airborne)
    expected = _brute_force_pairs(positions, airborne, 0.4)
    assert expected  # the sample has close pairs, so the test can fail
    assert {tuple(pair) for pair in found.tolist()} == expected


@pytest.mark.parametrize("count", [30, 300])
def test_the_kept_pair_list_stays_exact_while_vehicles_move(count: int) -> None:
    """Random walks of up to 0.3 m per call: the Verlet list must be rebuilt in time, never miss a pair."""
    rng = np.random.default_rng(5)
    positions = rng.uniform(0.0, 2.0 * np.sqrt(count), size=(3, count))
    airborne = np.ones(count, dtype=bool)
    checker = CollisionChecker(World(), 0.2)
    seen = 0
    for _ in range(60):
        positions = positions + rng.uniform(-0.3, 0.3, size=positions.shape) / np.sqrt(3.0)
        found = {tuple(pair) for pair in checker.vehicle_contacts(positions, airborne).tolist()}
        expected = _brute_force_pairs(positions, airborne, 0.4)
        assert found == expected
        seen += len(expected)
    assert seen > 0


def test_the_obstacle_check_stays_exact_while_vehicles_move() -> None:
    """Random walks around obstacles: skipping the clearance while it cannot matter never misses a touch."""
    world = World(
        obstacles=[
            Circle(center_m=(5.0, 5.0), radius_m=2.0),
            Segment(start_m=(0.0, 10.0), end_m=(10.0, 10.0), thickness_m=0.3, height_m=3.0),
            Polygon(vertices_m=[(12.0, 0.0), (15.0, 0.0), (15.0, 4.0)]),
        ]
    )
    rng = np.random.default_rng(8)
    positions = rng.uniform((0.0, 0.0, 0.0), (16.0, 12.0, 5.0), size=(40, 3)).T
    checker = CollisionChecker(world, 0.2)
    touched = 0
    for _ in range(300):
        positions = positions + rng.uniform(-0.15, 0.15, size=positions.shape)
        positions[2] = np.clip(positions[2], 0.0, 5.0)
        expected = distance_to_obstacles(positions.T, world.obstacles) < 0.2
        np.testing.assert_array_equal(checker.obstacle_contacts(positions), expected)
        touched += int(expected.sum())
    assert touched > 0
