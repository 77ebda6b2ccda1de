"""The agent's geofence watch: the floor only between the climb past it and the descent."""

from __future__ import annotations

from gcs.agents.fence_guard import FenceGuard
from protocols.mission_models import Geofence

FENCE = Geofence(min_m=(-10.0, -10.0, 2.0), max_m=(10.0, 10.0, 8.0))


def test_the_floor_is_judged_only_between_the_climb_and_the_descent() -> None:
    guard = FenceGuard(FENCE, max_decel_mps2=1.0, descent_t_us=50_000_000)
    assert guard.breach("F", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 1_000_000) is None  # taking off
    assert guard.breach("F", (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 5_000_000) is None
    sank = guard.breach("F", (0.0, 0.0, 1.5), (0.0, 0.0, 0.0), 9_000_000)
    assert sank == "F is 0.50 m outside the geofence (z min 2 m)"
    assert guard.breach("F", (0.0, 0.0, 0.5), (0.0, 0.0, -0.5), 51_000_000) is None  # landing


def test_a_floor_at_ground_level_is_not_breached_by_a_lift_off() -> None:
    guard = FenceGuard(Geofence(min_m=(-10.0, -10.0, 0.0), max_m=(10.0, 10.0, 8.0)), 1.0, 50_000_000)
    for z_m in (0.0, 0.01, 0.3, -0.02, 0.4):  # the first centimetres of a lift-off, and a sag
        assert guard.breach("L", (0.0, 0.0, z_m), (0.0, 0.0, 0.5), 1_000_000) is None
    assert guard.breach("L", (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), 5_000_000) is None
    assert guard.breach("L", (0.0, 0.0, -0.02), (0.0, 0.0, 0.0), 9_000_000) == (
        "L is 0.02 m outside the geofence (z min 0 m)"
    )


def test_a_breach_merely_ahead_is_not_acted_on_but_outside_is() -> None:
    guard = FenceGuard(FENCE, max_decel_mps2=1.0, descent_t_us=50_000_000)
    assert guard.breach("F", (9.5, 0.0, 5.0), (2.0, 0.0, 0.0), 5_000_000) is None  # would stop outside
    assert guard.breach("F", (10.2, 0.0, 5.0), (2.0, 0.0, 0.0), 5_000_000) == (
        "F is 0.20 m outside the geofence (x max 10 m)"
    )
