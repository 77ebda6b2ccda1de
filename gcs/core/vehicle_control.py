"""One vehicle's control step: own state + neighbours' states + role → attitude/thrust setpoint.

This is the only function an agent calls per control period. A vehicle given a reference r(t) is a
leader: it tracks the leader form of Eq. 8 (pinned to r, weighted by its neighbours) with the
position backstepping of Eq. 24. A vehicle without one is a follower: it tracks the follower form
of Eq. 8 with the sliding-mode law. Either way the commanded acceleration is bounded, inverted to
the paper-frame attitude and collective thrust by ``protocols.thrust_vector`` (the paper's
"attitude consensus", Eq. 30). Besides the setpoint it returns the acceleration for the agent to
publish, which its downstream neighbours feed forward at the next step (in lockstep, the state an
agent publishes for step k carries what it computed at step k − 1): a leader's achieved command, a
follower's command too, or, far from its leader, a relay of the acceleration it fed forward itself
(see :func:`gcs.core.consensus.passes_on_correction`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.core.consensus import consensus_target, passes_on_correction
from gcs.core.disturbance import DisturbanceEstimate, observe, with_command
from gcs.core.formation import sliding_mode_command
from gcs.core.gains import AccelerationLimits, ControlConfig
from gcs.core.position import backstepping_command
from gcs.core.reference import ReferenceSample
from protocols.formations import rotate_about_z
from protocols.thrust_vector import acceleration_of_attitude, attitude_of_acceleration

FloatArray = NDArray[np.float64]
Vector3 = tuple[float, float, float]


class ControlLaw(Enum):
    """Which law produced a setpoint."""

    BACKSTEPPING = "backstepping"  # a leader, Eq. 24 on the leader form of Eq. 8
    SLIDING_MODE = "sliding_mode"  # a follower, sliding mode on the follower form of Eq. 8


@dataclass(frozen=True)
class NeighbourInput:
    """What the control step uses of one neighbour's published state (ENU, SI).

    Attributes:
        pos_enu_m: its position at this step (3,).
        vel_enu_mps: its velocity at this step (3,).
        acc_enu_mps2: the acceleration it published for feed-forward (its
            ``ControlOutput.feed_forward_enu_mps2``) (3,).
        offset_m: its formation offset dⱼ₀, formation frame (3,).
        upstream: True when it is closer to a leader than this vehicle (fewer hops, see
            :func:`gcs.core.consensus.leader_hops`): only upstream accelerations are fed forward.
    """

    pos_enu_m: ArrayLike
    vel_enu_mps: ArrayLike
    acc_enu_mps2: ArrayLike
    offset_m: ArrayLike
    upstream: bool


@dataclass(frozen=True)
class ControlOutput:
    """A setpoint and what the agent publishes about it.

    Attributes:
        euler_rad: attitude setpoint ``[φ, θ, ψ]``, paper frame (ENU world, FLU body), rad.
        thrust_n: collective thrust setpoint, N (normalise with ``protocols.frames``).
        acc_cmd_enu_mps2: the ENU acceleration this setpoint produces once the attitude is reached,
            after every limit.
        target: the consensus reference ``(x̄ᵢᵈ, v̄ᵢᵈ, āᵢᵈ)`` the vehicle tracked this step.
        law: the control law used.
        feed_forward_enu_mps2: what to publish as ``acc_enu_mps2`` for the downstream neighbours'
            feed-forward: the acceleration a leader and a follower near it fly, its achieved
            command plus the disturbance it compensates (``acc_cmd_enu_mps2 + d̂``: the wind's
            share is each vehicle's own to compensate), the acceleration it fed forward itself
            (``target.acc_enu_mps2``) of a follower farther away (see
            :func:`gcs.core.consensus.passes_on_correction`).
        disturbance: the disturbance observer's state after this step, for the next one.
    """

    euler_rad: FloatArray
    thrust_n: float
    acc_cmd_enu_mps2: FloatArray
    target: ReferenceSample
    law: ControlLaw
    feed_forward_enu_mps2: FloatArray
    disturbance: DisturbanceEstimate


def limit_acceleration(acc_enu_mps2: ArrayLike, limits: AccelerationLimits) -> FloatArray:
    """Clip an ENU acceleration: horizontal magnitude (direction kept), then up and down bounds."""
    ax, ay, az = np.asarray(acc_enu_mps2, dtype=float).reshape(3).tolist()
    return np.array(_limited(ax, ay, az, limits))


def _limited(ax: float, ay: float, az: float, limits: AccelerationLimits) -> Vector3:
    horizontal = math.hypot(ax, ay)
    if horizontal > limits.horizontal_mps2:
        scale = limits.horizontal_mps2 / horizontal
        ax, ay = ax * scale, ay * scale
    return ax, ay, min(max(az, -limits.down_mps2), limits.up_mps2)


def _vector3(value: ArrayLike) -> Vector3:
    """A 3-vector as a tuple of floats (tuples of floats, what the agent passes, go through as they are)."""
    if type(value) is tuple and len(value) == 3:
        return value  # type: ignore[return-value]
    x, y, z = np.asarray(value, dtype=float).reshape(3).tolist()
    return (x, y, z)


def control_step(
    pos_enu_m: ArrayLike,
    vel_enu_mps: ArrayLike,
    offset_m: ArrayLike,
    neighbours: Sequence[NeighbourInput],
    reference: ReferenceSample | None,
    *,
    config: ControlConfig,
    yaw_setpoint_rad: float = 0.0,
    formation_heading_rad: float = 0.0,
    hops_to_leader: int = 1,
    t_s: float | None = None,
    disturbance: DisturbanceEstimate | None = None,
) -> ControlOutput:
    """Compute one vehicle's setpoint for this control period.

    The laws run on plain floats (``consensus_target``, ``sliding_mode_command``,
    ``backstepping_command``, ``attitude_of_acceleration``): on 3-vectors numpy's call overhead
    costs several times the arithmetic, and this runs once per vehicle per control period.

    Args:
        pos_enu_m: own measured position (3,), m.
        vel_enu_mps: own measured velocity (3,), m/s.
        offset_m: own formation offset dᵢ₀ (3,), formation frame, m (a leader's is usually zero).
        neighbours: the neighbours' states of this same step (may be empty for a leader).
        reference: the leader reference r(t) at this step if this vehicle is a leader, else None.
        config: gains, limits and options.
        yaw_setpoint_rad: heading to hold, paper frame (0 faces east), rad.
        formation_heading_rad: heading of the formation frame, used only when
            ``config.rotate_offsets_with_heading`` (Eq. 25); the rate of the rotation is neglected.
        hops_to_leader: this vehicle's hops to its leader in the neighbour graph
            (:func:`gcs.core.consensus.leader_hops`); decides what a follower publishes for
            feed-forward (:func:`gcs.core.consensus.passes_on_correction`). Ignored for a leader.
        t_s: the time of this step's sample (s, any fixed origin); with ``disturbance`` it feeds
            the disturbance observer (``gcs.core.disturbance``). None: no estimate, none used.
        disturbance: the observer's state from the previous step (``ControlOutput.disturbance``),
            None at the first step. Its estimate ``d̂`` is subtracted from the commanded
            acceleration of either law (the integral action against wind).

    Returns:
        The setpoint and the commanded acceleration to publish.

    Raises:
        ValueError: a follower (``reference`` None) without neighbours, or without an upstream one.
    """
    pos, vel = _vector3(pos_enu_m), _vector3(vel_enu_mps)
    own_offset = _vector3(offset_m)
    nb_offsets = [_vector3(n.offset_m) for n in neighbours]
    if config.rotate_offsets_with_heading:
        own_offset = _vector3(rotate_about_z(np.array(own_offset), formation_heading_rad))
        nb_offsets = [
            _vector3(o) for o in rotate_about_z(np.array(nb_offsets).reshape(-1, 3), formation_heading_rad)
        ]
    rows = [
        (_vector3(n.pos_enu_m), _vector3(n.vel_enu_mps), _vector3(n.acc_enu_mps2), offset, bool(n.upstream))
        for n, offset in zip(neighbours, nb_offsets, strict=True)
    ]
    leader = None
    if reference is not None:
        leader = (
            _vector3(reference.pos_enu_m),
            _vector3(reference.vel_enu_mps),
            _vector3(reference.acc_enu_mps2),
        )
    t_pos, t_vel, t_acc = consensus_target(own_offset, rows, leader, config.leader_neighbour_weight)
    e_pos = (t_pos[0] - pos[0], t_pos[1] - pos[1], t_pos[2] - pos[2])
    e_rate = (t_vel[0] - vel[0], t_vel[1] - vel[1], t_vel[2] - vel[2])
    if reference is None:
        law = ControlLaw.SLIDING_MODE
        acc = sliding_mode_command(e_pos, e_rate, t_acc, config.formation)
    else:
        law = ControlLaw.BACKSTEPPING
        acc = backstepping_command(e_pos, e_rate, t_acc, config.position)
    state = disturbance or DisturbanceEstimate()
    if t_s is not None and config.observer is not None:
        state = observe(state, float(t_s), pos, vel, config.observer)
    dx, dy, dz = state.estimate_enu_mps2
    acc = _limited(acc[0] - dx, acc[1] - dy, acc[2] - dz, config.acceleration)
    euler, thrust = attitude_of_acceleration(*acc, float(yaw_setpoint_rad), config.thrust)
    achieved = acceleration_of_attitude(euler, thrust, config.thrust.mass_kg, config.thrust.gravity_mps2)
    target = ReferenceSample(np.array(t_pos), np.array(t_vel), np.array(t_acc))
    flown = (achieved[0] + dx, achieved[1] + dy, achieved[2] + dz)
    feed_forward = np.array(
        flown
        if reference is not None or passes_on_correction(hops_to_leader, config.correction_hops)
        else t_acc
    )
    return ControlOutput(
        np.array(euler), thrust, np.array(achieved), target, law, feed_forward, with_command(state, achieved)
    )
