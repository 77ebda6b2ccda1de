"""The disturbance observer (``gcs.core.disturbance``): what it estimates, when it must not, and its use."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.core.disturbance import (
    AIRBORNE_M,
    MAX_ESTIMATE_MPS2,
    MAX_GAP_S,
    DisturbanceEstimate,
    observe,
    with_command,
)
from gcs.core.gains import ControlConfig, ObserverGains
from gcs.core.reference import LeaderReference, ReferenceProfile, ReferenceSample
from gcs.core.vehicle_control import control_step
from protocols.graph import complete_edges
from protocols.thrust_vector import ThrustLimits
from protocols.world import Wind, World
from sitl.core.fleet import Fleet
from sitl.core.params import SimParams

from .swarm_harness import S1_GOAL, S1_OFFSETS, S1_STARTS, Swarm, fly, thrust_limits

GAINS = ObserverGains()
PERIOD_S = 0.02


def _fly_model(disturbance: tuple[float, float, float], height_m: float, steps: int) -> DisturbanceEstimate:
    """The observer on its own plant model (lag, delay, drag) with a constant command and disturbance."""
    command = (0.5, -0.2, 0.1)
    alpha = 1.0 - math.exp(-PERIOD_S / GAINS.lag_s)
    lag, older, vel = np.zeros(3), np.zeros(3), np.zeros(3)
    state = DisturbanceEstimate()
    for k in range(steps):
        state = with_command(observe(state, k * PERIOD_S, (0.0, 0.0, height_m), tuple(vel), GAINS), command)
        new_lag = lag + alpha * (older - lag)
        vel = vel + PERIOD_S * (0.5 * (lag + new_lag) - GAINS.drag_per_s * vel + np.array(disturbance))
        lag, older = new_lag, np.array(command)
    return state


def test_the_estimate_converges_to_the_disturbance_on_the_nominal_plant() -> None:
    state = _fly_model((1.154, -0.3, 0.2), height_m=5.0, steps=round(3.0 / PERIOD_S))  # 10 τ
    assert state.estimate_enu_mps2 == pytest.approx((1.154, -0.3, 0.2), abs=0.01)


def test_the_estimate_is_frozen_on_the_ground() -> None:
    """Below AIRBORNE_M the ground's reaction would read as a disturbance: nothing is learnt."""
    state = _fly_model((2.0, 0.0, 0.0), height_m=AIRBORNE_M / 2, steps=200)
    assert state.estimate_enu_mps2 == (0.0, 0.0, 0.0)


def test_the_estimate_is_bounded() -> None:
    state = _fly_model((50.0, -50.0, 0.0), height_m=5.0, steps=200)
    assert state.estimate_enu_mps2[:2] == (MAX_ESTIMATE_MPS2, -MAX_ESTIMATE_MPS2)


def test_a_gap_between_samples_restarts_the_differencing_and_keeps_the_estimate() -> None:
    previous = DisturbanceEstimate(1.0, (0.0, 0.0, 0.0), estimate_enu_mps2=(0.4, 0.0, 0.0))
    after_gap = observe(previous, 1.0 + 2 * MAX_GAP_S, (0.0, 0.0, 5.0), (9.0, 0.0, 0.0), GAINS)
    assert after_gap.estimate_enu_mps2 == (0.4, 0.0, 0.0)
    assert after_gap.t_s == 1.0 + 2 * MAX_GAP_S
    assert after_gap.vel_enu_mps == (9.0, 0.0, 0.0)


def test_the_command_subtracts_the_estimate_and_the_feed_forward_is_net() -> None:
    """A leader on its reference with d̂ = (1, 0, 0) commands −1 m/s² east, and publishes 0: its
    neighbours must not take its wind compensation as the formation's acceleration."""
    config = ControlConfig(thrust=ThrustLimits(mass_kg=0.26, max_thrust_n=5.0, max_tilt_rad=0.5))
    still = ReferenceSample(np.array([0.0, 0.0, 5.0]), np.zeros(3), np.zeros(3))
    known = DisturbanceEstimate(estimate_enu_mps2=(1.0, 0.0, 0.0))
    out = control_step(
        [0.0, 0.0, 5.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [], still, config=config, disturbance=known
    )
    assert out.acc_cmd_enu_mps2 == pytest.approx([-1.0, 0.0, 0.0], abs=1e-9)
    assert out.feed_forward_enu_mps2 == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert out.disturbance.commands_enu_mps2[1] == pytest.approx((-1.0, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize(("wind_mps", "expected"), [(0.0, 0.0), (3.0, 0.1 / 0.26 * 3.0)])
def test_manoeuvres_do_not_wind_the_estimate_up(wind_mps: float, expected: float) -> None:
    """S1 (take-off from the ground, convergence from the starts, climb, cruise, stop): the estimate
    stays the air's. Measured: without wind at most 0.19 m/s² (at lift-off, vertical) and 0.000 at
    the end; in a 3 m/s wind 1.154 m/s² east at the end, (c/m) w exactly."""
    wind = Wind(constant_mps=(wind_mps, 0.0, 0.0))
    fleet = Fleet(4, SimParams(), World(wind=wind), np.random.default_rng(1), initial_pos_enu_m=S1_STARTS)
    reference = LeaderReference(
        S1_STARTS[0], [S1_GOAL], ReferenceProfile(cruise_speed_mps=0.5), climb_altitude_m=S1_GOAL[2]
    )
    estimates: list[list[tuple[float, float, float]]] = []
    fly(
        fleet,
        Swarm(S1_OFFSETS, complete_edges(4), 0, reference),
        ControlConfig(thrust=thrust_limits(fleet)),
        reference.end_s + 3.0,
        on_step=lambda _t, outputs: estimates.append(
            [o.disturbance.estimate_enu_mps2 for o in outputs.values()]
        ),
    )
    flown = np.array(estimates)
    assert np.abs(flown[:, :, 0]).max() <= expected + 0.3  # never beyond the air's
    assert np.abs(flown[round(4.0 / PERIOD_S) :, :, 0] - expected).max() <= 0.3  # learnt by 4 s
    assert np.abs(flown[:, :, 1:]).max() <= 0.3
    assert flown[-1, :, 0] == pytest.approx(expected, abs=0.01)
