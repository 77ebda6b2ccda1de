"""Test-only harness: fly a swarm in process on the SITL's ``Fleet`` with the GCS control step.

It does what the agents do, without sockets: every 20 ms (zero-order hold) each vehicle reads the
Fleet's telemetry of the current step, takes its neighbours' positions and velocities of that same
step and the feed-forward accelerations they published at the previous step (what a lockstep agent
has when it computes: states are published before the commands), calls
:func:`gcs.core.vehicle_control.control_step` and sends the setpoint with
``Fleet.set_attitude_target``. Metrics follow DESIGN.md and are computed from the telemetry.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.core.consensus import leader_hops
from gcs.core.gains import ControlConfig
from gcs.core.reference import LeaderReference, ReferenceProfile
from gcs.core.stability import stable_relay_depth
from gcs.core.vehicle_control import NeighbourInput, control_step
from protocols.frames import normalised_thrust
from protocols.graph import complete_edges
from protocols.mavlink_profile import PARAM_MASS_KG, PARAM_MAX_THRUST_N, CopterMode
from protocols.thrust_vector import ThrustLimits
from protocols.world import Gust, Turbulence, Wind, World
from sitl.core.fleet import Fleet
from sitl.core.params import SimParams

FloatArray = NDArray[np.float64]

CONTROL_PERIOD_US = 20_000
CONVERGED_M = 0.1

# Scenarios S1/S2 as in missions/paper-s1-diamond.yaml and paper-s2-wind.yaml.
S1_OFFSETS = np.array([[0.0, 0.0, 0.0], [-2.0, -2.0, 0.0], [0.0, -4.0, 0.0], [2.0, -2.0, 0.0]])
S1_STARTS = np.array([[0.0, 0.0, 0.0], [-3.0, 0.0, 0.0], [-1.0, -1.0, 0.0], [3.0, -4.0, 0.0]])
S1_GOAL = np.array([0.0, 10.0, 10.0])
S2_WIND = Wind(
    gusts=[
        Gust(start_s=20.0, end_s=22.5, peak_mps=(1.0, -1.0, 0.5), shape="half_sine"),
        Gust(start_s=22.5, end_s=25.0, peak_mps=(-1.0, 1.0, -0.5), shape="half_sine"),
    ]
)
# missions/paper-s2-turbulence.yaml: the gust plus Dryden turbulence that differs per vehicle.
S2_TURBULENCE = S2_WIND.model_copy(
    update={"turbulence": Turbulence(intensity_mps=(0.3, 0.3, 0.15), length_scale_m=(200.0, 200.0, 50.0))}
)


@dataclass(frozen=True)
class Swarm:
    """A formation to fly: offsets dᵢ₀ (N, 3), undirected edges, the leader's index and reference."""

    offsets_m: FloatArray
    edges: Sequence[tuple[int, int]]
    leader: int
    reference: LeaderReference

    def neighbours(self) -> list[list[int]]:
        """Neighbour lists per vehicle."""
        table: list[list[int]] = [[] for _ in range(len(self.offsets_m))]
        for a, b in self.edges:
            table[a].append(b)
            table[b].append(a)
        return table


@dataclass(frozen=True)
class Flight:
    """Telemetry of a flight sampled at the control rate: ``t_s`` (K,), positions (K, N, 3)."""

    t_s: FloatArray
    pos_enu_m: FloatArray
    vel_enu_mps: FloatArray
    leader_target_m: FloatArray  # the reference r(t) the leader was given, (K, 3)
    swarm: Swarm

    def formation_errors(self) -> FloatArray:
        """‖(pᵢ − p_leader) − dᵢ‖ per step and follower, (K, N − 1), m."""
        lead = self.swarm.leader
        followers = [i for i in range(self.pos_enu_m.shape[1]) if i != lead]
        relative = self.pos_enu_m[:, followers] - self.pos_enu_m[:, [lead]]
        slots = self.swarm.offsets_m[followers] - self.swarm.offsets_m[lead]
        return np.linalg.norm(relative - slots[None], axis=-1)

    def worst_error(self) -> FloatArray:
        """The largest follower formation error at each step (K,), m."""
        return self.formation_errors().max(axis=1)

    def liftoff_s(self, height_m: float = 0.05) -> float:
        """First time the leader is ``height_m`` above its start."""
        lead = self.pos_enu_m[:, self.swarm.leader, 2]
        return float(self.t_s[np.argmax(lead > lead[0] + height_m)])

    def settled_s(self, after_s: float = 0.0, until_s: float | None = None) -> float:
        """First time after ``after_s`` from which the worst error stays below 0.1 m until ``until_s``."""
        window = (self.t_s >= after_s) & (self.t_s <= (np.inf if until_s is None else until_s))
        above = np.nonzero(window & (self.worst_error() >= CONVERGED_M))[0]
        return float(self.t_s[window][0]) if len(above) == 0 else float(self.t_s[above[-1]] + 0.02)

    def rms_error(self, start_s: float, end_s: float) -> float:
        """RMS of all followers' formation errors over ``[start_s, end_s]``, m."""
        window = (self.t_s >= start_s) & (self.t_s <= end_s)
        return float(np.sqrt(np.mean(np.square(self.formation_errors()[window]))))

    def peak_error(self, start_s: float, end_s: float) -> float:
        """Largest formation error over ``[start_s, end_s]``, m."""
        window = (self.t_s >= start_s) & (self.t_s <= end_s)
        return float(self.worst_error()[window].max())

    def min_separation(self) -> float:
        """Smallest vehicle–vehicle distance over the flight, m."""
        pos = self.pos_enu_m
        d = np.linalg.norm(pos[:, :, None] - pos[:, None, :], axis=-1)
        n = pos.shape[1]
        d[:, np.arange(n), np.arange(n)] = np.inf
        return float(d.min())


def thrust_limits(fleet, max_tilt_deg: float = 30.0, max_thrust_fraction: float = 0.9) -> ThrustLimits:
    """The inversion limits from the vehicle's parameters (as an agent reads them over MAVLink) and
    the mission's safety limits (defaults: the paper missions' 30° tilt, 90 % of the maximum thrust)."""
    return ThrustLimits(
        mass_kg=fleet.get_param(PARAM_MASS_KG),
        max_thrust_n=max_thrust_fraction * fleet.get_param(PARAM_MAX_THRUST_N),
        max_tilt_rad=np.deg2rad(max_tilt_deg),
    )


def fly(
    fleet,
    swarm: Swarm,
    config: ControlConfig,
    duration_s: float,
    on_step: Callable[[float, dict], None] | None = None,
) -> Flight:
    """Arm every vehicle in GUIDED and fly ``swarm`` for ``duration_s`` in 20 ms lockstep.

    ``on_step(t_s, outputs)`` (optional) sees every step's control outputs, keyed by vehicle.
    """
    count = fleet.count
    # The relay depth the agents fly this graph with (gcs.flight.plan.control_config schedules it).
    depth, _ = stable_relay_depth(count, swarm.edges, [swarm.leader], config, CONTROL_PERIOD_US * 1e-6)
    config = dataclasses.replace(config, correction_hops=depth)
    for i in range(count):
        assert fleet.set_mode(i, CopterMode.GUIDED).accepted
        assert fleet.arm(i).accepted
    max_thrust = fleet.get_param(PARAM_MAX_THRUST_N)  # normalise by the vehicle's, not the limit
    table = swarm.neighbours()
    hops = leader_hops(count, swarm.edges, [swarm.leader])
    published_acc = np.zeros((count, 3))
    observers: list = [None] * count
    times, positions, velocities, targets = [], [], [], []
    t0_us = fleet.time_us
    for _ in range(round(duration_s * 1e6 / CONTROL_PERIOD_US)):
        telemetry = fleet.telemetry()
        t_s = (fleet.time_us - t0_us) * 1e-6
        # As LOCAL_POSITION_NED carries them to an agent: float32 (the rounding also excites any
        # unstable mode, as on the real path; exact doubles left one of the ring asleep).
        pos = np.array(telemetry.pos_enu_m, dtype=np.float32).astype(float)
        vel = np.array(telemetry.vel_enu_mps, dtype=np.float32).astype(float)
        reference = swarm.reference.sample(t_s)
        outputs = {}
        for i in range(count):
            neighbours = [
                NeighbourInput(
                    pos[j], vel[j], published_acc[j], swarm.offsets_m[j], upstream=hops[j] < hops[i]
                )
                for j in table[i]
            ]
            outputs[i] = control_step(
                pos[i],
                vel[i],
                swarm.offsets_m[i],
                neighbours,
                reference if i == swarm.leader else None,
                config=config,
                hops_to_leader=int(hops[i]),
                t_s=t_s,
                disturbance=observers[i],
            )
        for i, out in outputs.items():
            observers[i] = out.disturbance
            fleet.set_attitude_target(i, out.euler_rad, float(normalised_thrust(out.thrust_n, max_thrust)))
            published_acc[i] = out.feed_forward_enu_mps2
        if on_step is not None:
            on_step(t_s, outputs)
        times.append(t_s)
        positions.append(pos)
        velocities.append(vel)
        targets.append(reference.pos_enu_m)
        fleet.step(CONTROL_PERIOD_US)
    return Flight(np.array(times), np.array(positions), np.array(velocities), np.array(targets), swarm)


def fly_s1(
    wind: Wind, config: ControlConfig | None = None, params: SimParams | None = None
) -> tuple[Flight, Fleet]:
    """S1 (S2 with ``S2_WIND``) as the missions fly it: complete graph, 1 m/s climb, 0.5 m/s cruise."""
    fleet = Fleet(
        4, params or SimParams(), World(wind=wind), np.random.default_rng(1), initial_pos_enu_m=S1_STARTS
    )
    reference = LeaderReference(
        S1_STARTS[0], [S1_GOAL], ReferenceProfile(cruise_speed_mps=0.5), climb_altitude_m=S1_GOAL[2]
    )
    swarm = Swarm(S1_OFFSETS, complete_edges(4), 0, reference)
    flight = fly(fleet, swarm, config or ControlConfig(thrust=thrust_limits(fleet)), reference.end_s + 3.0)
    return flight, fleet


def main() -> None:
    """Print the S1/S2 figures: ``python -m tests.unit.gcs.swarm_harness`` from the repository root."""
    for name, wind in (("S1", Wind()), ("S2", S2_WIND), ("S2 turbulence", S2_TURBULENCE)):
        flight, _ = fly_s1(wind)
        liftoff, settled = flight.liftoff_s(), flight.settled_s()
        deviation = np.linalg.norm(flight.pos_enu_m[:, 0] - flight.leader_target_m, axis=1)
        gust = (flight.t_s >= 20.0) & (flight.t_s <= 26.0)
        print(
            f"{name}: lift-off {liftoff:.2f} s, settled < 0.1 m {settled - liftoff:.2f} s after lift-off, "
            f"steady RMS {flight.rms_error(settled, flight.t_s[-1]):.4f} m, "
            f"peak 20-26 s {flight.peak_error(20.0, 26.0):.4f} m, "
            f"leader path deviation max {deviation.max():.3f} m (20-26 s {deviation[gust].max():.3f} m), "
            f"goal error {np.linalg.norm(flight.pos_enu_m[-1, 0] - S1_GOAL):.4f} m, "
            f"min separation {flight.min_separation():.2f} m"
        )


if __name__ == "__main__":
    main()
