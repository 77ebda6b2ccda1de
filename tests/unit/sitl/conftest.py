"""Helpers for the SITL core tests: fleets in known states, flown in lockstep by hand."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from protocols.mavlink_profile import CopterMode
from protocols.world import World
from sitl.core import Fleet, FleetEvent, SimParams

CONTROL_PERIOD_US = 20_000


def hover_fraction(params: SimParams) -> float:
    """The normalised thrust that carries the weight."""
    vehicle = params.vehicle
    return vehicle.mass_kg * vehicle.gravity_mps2 / vehicle.max_thrust_n


def make_fleet(
    count: int = 1,
    params: SimParams | None = None,
    world: World | None = None,
    positions: list[tuple[float, float, float]] | None = None,
    seed: int = 7,
) -> Fleet:
    """A fleet with deterministic randomness; positions default to a 2 m grid on the ground."""
    return Fleet(
        count,
        params or SimParams(),
        world or World(),
        np.random.default_rng(seed),
        initial_pos_enu_m=positions,
    )


def offboard(fleet: Fleet, indices: list[int] | None = None) -> None:
    """Put vehicles in GUIDED, armed, with a level hover setpoint (following after one period)."""
    for i in indices if indices is not None else range(fleet.count):
        assert fleet.set_mode(i, CopterMode.GUIDED).accepted
        assert fleet.arm(i).accepted
        assert fleet.set_attitude_target(i, np.array([0.0, 0.0, 0.0]), hover_fraction(fleet.params)).accepted


def fly(
    fleet: Fleet,
    seconds: float,
    setpoint: Callable[[Fleet], tuple[np.ndarray | None, float | None]] | None = None,
    indices: list[int] | None = None,
) -> list[FleetEvent]:
    """Advance in control periods; before each, send ``setpoint(fleet)`` to ``indices`` (if given)."""
    events: list[FleetEvent] = []
    for _ in range(round(seconds * 1e6 / CONTROL_PERIOD_US)):
        if setpoint is not None:
            euler, thrust = setpoint(fleet)
            for i in indices if indices is not None else range(fleet.count):
                outcome = fleet.set_attitude_target(i, euler, thrust)
                assert outcome.accepted or outcome.reason == "crashed", outcome.reason
        events.extend(fleet.step(CONTROL_PERIOD_US))
    return events


def fly_until(fleet: Fleet, condition: Callable[[Fleet], bool], timeout_s: float) -> list[FleetEvent]:
    """Advance period by period until ``condition(fleet)`` holds; fail after ``timeout_s`` simulated."""
    events: list[FleetEvent] = []
    for _ in range(round(timeout_s * 1e6 / CONTROL_PERIOD_US)):
        if condition(fleet):
            return events
        events.extend(fleet.step(CONTROL_PERIOD_US))
    pytest.fail(f"condition not met within {timeout_s} s of simulated time")
