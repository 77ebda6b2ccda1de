"""The control laws in closed loop on the SITL's own dynamics (``sitl.core.fleet.Fleet``), in process.

Every test flies the real Fleet (Eq. 11–12 with rotor saturation, drag, ground contact and the
onboard backstepping attitude loop) in 20 ms zero-order-hold lockstep, with setpoints from
``gcs.core.vehicle_control.control_step`` and neighbour states of the same step (see
``swarm_harness``). The S1/S2 numbers are DESIGN.md's; the figures measured are in the docstrings.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from gcs.core.formation import formation_errors, sliding_surface
from gcs.core.gains import ControlConfig
from gcs.core.position import backstepping_errors, backstepping_lyapunov
from gcs.core.reference import LeaderReference, ReferenceProfile, ReferenceSample
from protocols.formations import generate
from protocols.graph import complete_edges, nearest_k_edges, ring_edges
from protocols.world import Wind, World
from sitl.core.fleet import Fleet
from sitl.core.params import SimParams

from .swarm_harness import S1_GOAL, S2_WIND, Flight, Swarm, fly, fly_s1, thrust_limits

MIN_SEPARATION_M = 1.0  # the paper missions' safety.min_separation_m


def _fleet(starts: np.ndarray) -> Fleet:
    return Fleet(len(starts), SimParams(), World(), np.random.default_rng(1), initial_pos_enu_m=starts)


def test_s1_diamond_converges_within_5_s_of_liftoff_and_reaches_the_goal() -> None:
    """Measured: lift-off 0.60 s, settled below 0.1 m 2.08 s later, RMS 0.006 m, goal error 0.1 mm.

    The straight convergence paths of S1 do not cross (F1 moves within x ∈ [−3, −2], F2 within
    [−1, 0], F3 within [2, 3]); the closest pair is the start itself, L–F2 at 1.41 m.
    """
    flight, fleet = fly_s1(Wind())
    liftoff = flight.liftoff_s()
    settled = flight.settled_s()
    assert settled - liftoff <= 5.0
    assert flight.rms_error(settled, flight.t_s[-1]) <= 0.02
    assert np.linalg.norm(flight.pos_enu_m[-1, 0] - S1_GOAL) <= 0.2
    assert flight.min_separation() >= MIN_SEPARATION_M
    assert not np.any(fleet.telemetry().crashed)


def test_s2_gust_keeps_the_formation_and_recovers_within_1_s() -> None:
    """Measured: peak formation error 0.003 m over 20–26 s (never above 0.1 m); the leader's own
    deviation from its path peaks at 0.064 m in the gust (leader weight 0.25 on a complete graph;
    0.12 m before the disturbance observer)."""
    flight, _ = fly_s1(S2_WIND)
    assert flight.peak_error(20.0, 26.0) <= 0.05
    assert flight.settled_s(after_s=flight.liftoff_s(), until_s=flight.t_s[-1]) <= 25.0 + 1.0
    assert np.linalg.norm(flight.pos_enu_m[-1, 0] - S1_GOAL) <= 0.2


class _Hold:
    """A reference that climbs to ``height`` and then follows ``after(t)`` from ``t_switch_s``."""

    def __init__(self, height_m: float, t_switch_s: float, after) -> None:
        self._climb = LeaderReference([0.0, 0.0, 0.0], [], ReferenceProfile(), climb_altitude_m=height_m)
        self._t_switch_s, self._after = t_switch_s, after

    def sample(self, t_s: float) -> ReferenceSample:
        return self._climb.sample(t_s) if t_s < self._t_switch_s else self._after(t_s - self._t_switch_s)


def _fly_leader(reference, duration_s: float) -> Flight:
    fleet = _fleet(np.zeros((1, 3)))
    swarm = Swarm(np.zeros((1, 3)), [], 0, reference)
    return fly(fleet, swarm, ControlConfig(thrust=thrust_limits(fleet)), duration_s)


def test_leader_tracks_a_step() -> None:
    """A 1 m step east at hover: measured within 5 cm after 1.8 s, no overshoot, altitude ±2 cm."""
    target = np.array([1.0, 0.0, 5.0])
    reference = _Hold(5.0, 8.0, lambda _t: ReferenceSample(target, np.zeros(3), np.zeros(3)))
    flight = _fly_leader(reference, 13.0)
    x = flight.pos_enu_m[:, 0, 0]
    after = flight.t_s >= 8.0
    error = np.linalg.norm(flight.pos_enu_m[:, 0] - target, axis=1)
    assert np.all(error[flight.t_s >= 11.0] < 0.05)
    assert x[after].max() < 1.0 + 0.1
    assert np.all(np.abs(flight.pos_enu_m[after, 0, 2] - 5.0) < 0.1)


def test_leader_tracks_a_ramp_with_a_small_constant_lag() -> None:
    """1 m/s north from hover: the lag settles to the drag's, (c/m)·v / (1 + k9 k10) ≈ 0.038 m."""
    start = np.array([0.0, 0.0, 5.0])
    velocity = np.array([0.0, 1.0, 0.0])
    reference = _Hold(5.0, 8.0, lambda t: ReferenceSample(start + velocity * t, velocity, np.zeros(3)))
    flight = _fly_leader(reference, 16.0)
    late = flight.t_s >= 12.0
    error = flight.leader_target_m[late] - flight.pos_enu_m[late, 0]
    assert np.all(np.abs(error[:, 1]) < 0.06)
    assert np.all(np.abs(error[:, [0, 2]]) < 0.02)
    assert np.ptp(error[:, 1]) < 0.01  # constant: no oscillation, no growing lag


def test_leader_lyapunov_function_decreases_after_a_small_step() -> None:
    """Eq. 15's V = Σ ½e_p² + ½e_v² decreases along the flown trajectory (no limit is reached).

    V̇ = −k_p e_p² − k_v e_v² holds for the commanded acceleration; the vehicle realises it through
    its attitude loop within ~0.2 s, which the theory neglects, so V is compared 0.2 s apart and
    while it is above 2 % of its start. Measured: 0.236 → 0.0026 in 0.8 s, then a bump of 1.7e-4
    (the attitude loop's lag) and a monotone decay to 2e-6 at 3 s.
    """
    target = np.array([0.2, -0.2, 5.1])
    reference = _Hold(5.0, 8.0, lambda _t: ReferenceSample(target, np.zeros(3), np.zeros(3)))
    config_gains = ControlConfig(thrust=thrust_limits(_fleet(np.zeros((1, 3))))).position
    flight = _fly_leader(reference, 11.0)
    values = []
    for pos, vel, t in zip(flight.pos_enu_m[:, 0], flight.vel_enu_mps[:, 0], flight.t_s, strict=True):
        if t >= 8.0:
            e_pos, e_vel = backstepping_errors(pos, vel, reference.sample(t), config_gains)
            values.append(float(backstepping_lyapunov(e_pos, e_vel).sum()))
    sampled = np.array(values[::10])
    assert sampled[0] > 0.05
    significant = sampled > 0.02 * sampled[0]
    assert np.count_nonzero(significant) >= 3
    assert np.all(np.diff(sampled[significant]) < 0.0)
    assert sampled[-1] < 1e-4 * sampled[0]


def _scattered_starts(count: int, seed: int) -> np.ndarray:
    """Ground positions in a 10 m square, at least 1.5 m apart (rejection sampling, seeded)."""
    rng = np.random.default_rng(seed)
    points: list[np.ndarray] = []
    while len(points) < count:
        candidate = np.append(rng.uniform(-5.0, 5.0, 2), 0.0)
        if all(np.linalg.norm(candidate - p) >= 1.5 for p in points):
            points.append(candidate)
    return np.array(points)


@pytest.mark.parametrize(
    ("kind", "edges"),
    [
        ("diamond", complete_edges(5)),
        ("line", [(k, k + 1) for k in range(4)]),  # single file: each hears the one ahead and behind
        ("v", ring_edges(5)),
    ],
)
def test_followers_converge_from_scattered_starts(kind: str, edges: list[tuple[int, int]]) -> None:
    """Five vehicles, scattered on the ground, form up around a leader that climbs to 5 m.

    Slots are assigned to followers by least total squared distance
    (``scipy.optimize.linear_sum_assignment``), whose straight paths never cross; with any other
    assignment they may, and the separation check below is what would catch it.
    Measured: settled 3.5 s (diamond, complete graph), 4.5 s (line, a chain: errors pass down
    it), 2.7 s (V, ring) after lift-off; closest pair 0.85 m (diamond). The bound is 6 s: S1's 5 s
    target is asserted on S1, these starts are up to 9 m from their slots.
    """
    starts = _scattered_starts(5, seed=7)
    slots = generate(kind, 5, 2.0)
    # The leader (vehicle 0) takes slot 0; followers get the slots relative to where it starts.
    followers = np.arange(1, 5)
    cost = np.linalg.norm(starts[followers, None, :2] - (starts[0, :2] + slots[None, 1:, :2]), axis=-1) ** 2
    rows, cols = linear_sum_assignment(cost)
    offsets = np.zeros((5, 3))
    offsets[followers[rows]] = slots[1 + cols]
    reference = LeaderReference(starts[0], [], ReferenceProfile(), climb_altitude_m=5.0)
    fleet = _fleet(starts)
    flight = fly(fleet, Swarm(offsets, edges, 0, reference), ControlConfig(thrust=thrust_limits(fleet)), 10.0)
    assert flight.settled_s() - flight.liftoff_s() <= 6.0
    assert flight.worst_error()[-1] < 0.02
    assert flight.min_separation() >= 0.5
    assert not np.any(fleet.telemetry().crashed)


def test_follower_reaches_the_boundary_layer_and_stays_in_it() -> None:
    """Eq. 27's reaching condition along a flown trajectory: |s| shrinks while outside the layer.

    A follower starts on the ground 3.2 m from its slot beside a leader that climbs. Measured:
    ‖s‖∞ falls from 7.5 to 0.64 m/s in 1.0 s (the ideal ṡ = −η − k s takes 0.81 s; the attitude
    loop's lag and the acceleration limit take the rest), then stays inside Φ = 0.5 m/s.
    """
    starts = np.array([[0.0, 0.0, 0.0], [-1.0, -3.0, 0.0]])
    offsets = np.array([[0.0, 0.0, 0.0], [-2.0, 0.0, 0.0]])
    fleet = _fleet(starts)
    config = ControlConfig(thrust=thrust_limits(fleet))
    targets: list[ReferenceSample] = []
    reference = LeaderReference(starts[0], [], ReferenceProfile(), climb_altitude_m=5.0)
    flight = fly(
        fleet,
        Swarm(offsets, [(0, 1)], 0, reference),
        config,
        6.0,
        on_step=lambda _t, outputs: targets.append(outputs[1].target),
    )
    surface = np.array(
        [
            np.abs(sliding_surface(*formation_errors(pos, vel, target), config.formation)).max()
            for pos, vel, target in zip(
                flight.pos_enu_m[:, 1], flight.vel_enu_mps[:, 1], targets, strict=True
            )
        ]
    )
    phi = config.formation.phi
    sampled = surface[::5]  # every 0.1 s
    outside = np.flatnonzero(sampled > phi)
    assert sampled[0] > 10 * phi
    assert np.all(np.diff(sampled[: outside[-1] + 2]) < 0.0)
    reached_s = flight.t_s[::5][outside[-1] + 1]
    assert reached_s <= 1.5
    assert np.all(surface[flight.t_s >= reached_s] <= phi)


class _Mission:
    """The leader reference of a flight plan: climb, the path, rest at the goal, then the descent."""

    def __init__(self, start_m: np.ndarray, goal_m: np.ndarray, rest_s: float) -> None:
        profile = ReferenceProfile(cruise_speed_mps=1.0, climb_speed_mps=1.0, descent_speed_mps=1.0)
        self.cruise = LeaderReference(start_m, [goal_m], profile, climb_altitude_m=goal_m[2])
        self.land_s = self.cruise.end_s + rest_s
        self.descent = LeaderReference(goal_m, [], profile, t0_s=self.land_s, land_altitude_m=0.0)

    def sample(self, t_s: float) -> ReferenceSample:
        return self.cruise.sample(t_s) if t_s < self.land_s else self.descent.sample(t_s)


def test_a_128_vehicle_grid_on_nearest_4_climbs_and_lands_without_a_vertical_wave() -> None:
    """benchmarks/mission_speed.py's 128 grid (12 columns, 2 m, 4 nearest, up to 17 hops), in process.

    Fed forward along its hops, the command of every vehicle on the way to the leader overshot the
    3 m climb to 4.07 m and kept a ±0.5 m vertical wave (formation error 0.95 m at the goal) until
    eight vehicles hit the ground at 3.5 m/s in the descent. With no more than three followers'
    corrections in any feed-forward (``CORRECTION_HOPS``), measured: highest 3.14 m, formation
    error at the end of the rest at the goal 0.17 m, fastest descent 0.98 m/s, nothing crashed.
    """
    columns, count = 12, 128
    offsets = np.array([[-2.0 * (i % columns), -2.0 * (i // columns), 0.0] for i in range(count)])
    reference = _Mission(offsets[0], np.array([0.0, 5.0, 3.0]), rest_s=2.0)
    fleet = _fleet(offsets)
    swarm = Swarm(offsets, nearest_k_edges(offsets, 4), 0, reference)
    flight = fly(fleet, swarm, ControlConfig(thrust=thrust_limits(fleet)), reference.descent.end_s)
    at_goal = (flight.t_s >= reference.land_s - 1.0) & (flight.t_s < reference.land_s)
    assert flight.pos_enu_m[..., 2].max() <= 3.3
    assert flight.formation_errors()[at_goal].max() <= 0.25
    assert flight.vel_enu_mps[..., 2].min() >= -1.5
    assert not np.any(fleet.telemetry().crashed)
