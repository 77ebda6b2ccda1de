"""Crosswind and sparse topologies in closed loop on the SITL's Fleet, in process (issue 11, classes 9, 4).

The swarms fly ``swarm_harness.fly`` (20 ms lockstep, telemetry rounded to float32 as MAVLink
carries it, the relay depth scheduled per graph as the agents do). Figures measured are in the
docstrings.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gcs.core.gains import ControlConfig, FormationGains
from gcs.core.reference import LeaderReference, ReferenceProfile
from protocols.formations import generate
from protocols.graph import complete_edges, ring_edges
from protocols.world import Wind, World
from sitl.core.fleet import Fleet
from sitl.core.params import SimParams

from .swarm_harness import S1_GOAL, S1_OFFSETS, S1_STARTS, Swarm, fly, thrust_limits

CROSSWIND = Wind(constant_mps=(3.0, 0.0, 0.0))  # across S1's northbound cruise


def _crosswind_offsets(observer: bool) -> tuple[float, float]:
    """Worst steady offset (m) of the leader from r and of a follower from r + dᵢ over S1's cruise
    and the rest at the goal, in a 3 m/s crosswind, with or without the disturbance observer."""
    fleet = Fleet(
        4, SimParams(), World(wind=CROSSWIND), np.random.default_rng(1), initial_pos_enu_m=S1_STARTS
    )
    reference = LeaderReference(
        S1_STARTS[0], [S1_GOAL], ReferenceProfile(cruise_speed_mps=0.5), climb_altitude_m=S1_GOAL[2]
    )
    config = ControlConfig(thrust=thrust_limits(fleet))
    if not observer:
        config = dataclasses.replace(config, observer=None)
    flight = fly(fleet, Swarm(S1_OFFSETS, complete_edges(4), 0, reference), config, reference.end_s + 4.0)
    steady = flight.t_s >= 15.0  # 5 s into the cruise
    slots = flight.leader_target_m[:, None, :] + S1_OFFSETS[None]
    offsets = np.linalg.norm(flight.pos_enu_m - slots, axis=-1)[steady]
    return float(offsets[:, 0].max()), float(offsets[:, 1:].max())


def test_crosswind_leaves_no_steady_offset_on_leader_or_follower() -> None:
    """Measured (worst over the cruise and the rest, the cruise's own start/stop lag included):
    leader 0.034 m, followers 0.034 m with the disturbance observer; without it 0.205 m and
    0.205 m (the followers fed forward the leader's wind-paying command and followed it downwind)."""
    leader, follower = _crosswind_offsets(observer=True)
    assert leader <= 0.05
    assert follower <= 0.05
    leader_without, follower_without = _crosswind_offsets(observer=False)
    assert leader_without > 0.15
    assert follower_without > 0.15


def _corners(count: int, edges: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray, float]:
    """Fly a 3-column grid through three 90° corners at 1 m/s, then rest 12 s at the goal: the
    worst formation error per step, the times, and when the rest began."""
    offsets = generate("grid", count, 2.5, columns=3)
    fleet = Fleet(count, SimParams(), World(), np.random.default_rng(1), initial_pos_enu_m=offsets)
    route = np.array([[0.0, 15.0, 5.0], [15.0, 15.0, 5.0], [15.0, 0.0, 5.0]])
    reference = LeaderReference(
        offsets[0], route, ReferenceProfile(cruise_speed_mps=1.0), climb_altitude_m=5.0
    )
    flight = fly(
        fleet,
        Swarm(offsets, edges, 0, reference),
        ControlConfig(thrust=thrust_limits(fleet)),
        reference.end_s + 12.0,
    )
    assert not np.any(fleet.telemetry().crashed)
    return flight.worst_error(), flight.t_s, reference.end_s


@pytest.mark.parametrize(
    ("count", "kind"), [(4, "ring"), (9, "ring"), (16, "ring"), (5, "chain"), (16, "chain")]
)
def test_sparse_graphs_fly_corners_without_a_growing_oscillation(count: int, kind: str) -> None:
    """Measured on the 9-vehicle ring: relay depth 4 grew an antisymmetric oscillation from the
    last corner on (worst error 0.60 m, still 0.6 m at rest, period ≈ 1.5 s, as the real path
    flew it); scheduled to depth 2, worst 0.057 m in the corners, 0.4 mm at the end of the rest.
    Ring of 16: 0.15 m, 6 mm; chain of 16 (depth 4): 0.33 m in the corners, 8 mm, decaying."""
    edges = ring_edges(count) if kind == "ring" else [(k, k + 1) for k in range(count - 1)]
    worst, t_s, rest_s = _corners(count, edges)
    assert worst.max() <= 0.5  # the verdict's default safety.max_formation_error_m
    late = t_s >= t_s[-1] - 2.0
    assert worst[late].max() <= 0.02
    assert worst[late].max() <= worst[(t_s >= rest_s) & (t_s < rest_s + 2.0)].max()  # decaying at rest


def test_what_check_refuses_does_oscillate() -> None:
    """λ = 5, k = 6 (the S3 missions' gains) on a chain of 9: the model's ρ = 1.0033 at every relay
    depth, so `check` refuses it. Flown here anyway, measured: worst error 1.1 m, and 0.16–0.19 m
    over the last 2 s of a 12 s rest at the goal (an oscillation that does not decay)."""
    fleet = Fleet(1, SimParams(), World(), np.random.default_rng(1))
    stiff = dataclasses.replace(
        ControlConfig(thrust=thrust_limits(fleet)), formation=FormationGains(lam=5.0, k=6.0)
    )
    offsets = generate("grid", 9, 2.5, columns=3)
    fleet = Fleet(9, SimParams(), World(), np.random.default_rng(1), initial_pos_enu_m=offsets)
    route = np.array([[0.0, 15.0, 5.0], [15.0, 15.0, 5.0], [15.0, 0.0, 5.0]])
    reference = LeaderReference(
        offsets[0], route, ReferenceProfile(cruise_speed_mps=1.0), climb_altitude_m=5.0
    )
    chain = Swarm(offsets, [(k, k + 1) for k in range(8)], 0, reference)
    flight = fly(fleet, chain, stiff, reference.end_s + 12.0)
    assert flight.worst_error()[flight.t_s >= flight.t_s[-1] - 2.0].max() > 0.1
