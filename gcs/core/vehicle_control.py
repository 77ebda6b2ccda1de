"""One vehicle's control step: own state + neighbours' states + role → attitude/thrust setpoint.

This is the only function an agent calls per control period. A vehicle given a reference r(t) is a
leader: it tracks the leader form of Eq. 8 (pinned to r, weighted by its neighbours) with the
position backstepping of Eq. 24. A vehicle without one is a follower: it tracks the follower form
of Eq. 8 with the sliding-mode law. Either way the commanded acceleration is bounded, inverted to
the paper-frame attitude and collective thrust by ``protocols.thrust_vector`` (the paper's
"attitude consensus", Eq. 30), and the acceleration that setpoint really produces is returned for
the agent to publish: its neighbours feed it forward at the next step (in lockstep, the state an
agent publishes for step k carries the acceleration it commanded at step k − 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.core.consensus import consensus_reference
from gcs.core.formation import sliding_mode_acceleration
from gcs.core.gains import AccelerationLimits, ControlConfig
from gcs.core.position import backstepping_acceleration
from gcs.core.reference import ReferenceSample
from protocols.formations import rotate_about_z
from protocols.thrust_vector import acceleration_from_attitude, attitude_from_acceleration

FloatArray = NDArray[np.float64]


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
        acc_enu_mps2: the acceleration it commanded (its ``ControlOutput.acc_cmd_enu_mps2``) (3,).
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
            after every limit: publish it as ``acc_enu_mps2`` for the neighbours' feed-forward.
        target: the consensus reference ``(x̄ᵢᵈ, v̄ᵢᵈ, āᵢᵈ)`` the vehicle tracked this step.
        law: the control law used.
    """

    euler_rad: FloatArray
    thrust_n: float
    acc_cmd_enu_mps2: FloatArray
    target: ReferenceSample
    law: ControlLaw


def limit_acceleration(acc_enu_mps2: ArrayLike, limits: AccelerationLimits) -> FloatArray:
    """Clip an ENU acceleration: horizontal magnitude (direction kept), then up and down bounds."""
    acc = np.array(acc_enu_mps2, dtype=float).reshape(3)
    horizontal = float(np.hypot(acc[0], acc[1]))
    if horizontal > limits.horizontal_mps2:
        acc[:2] *= limits.horizontal_mps2 / horizontal
    acc[2] = min(max(acc[2], -limits.down_mps2), limits.up_mps2)
    return acc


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
) -> ControlOutput:
    """Compute one vehicle's setpoint for this control period.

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

    Returns:
        The setpoint and the commanded acceleration to publish.

    Raises:
        ValueError: a follower (``reference`` None) without neighbours, or without an upstream one.
    """
    own_offset = np.asarray(offset_m, dtype=float).reshape(3)
    nb_offsets = np.array([n.offset_m for n in neighbours], dtype=float).reshape(-1, 3)
    if config.rotate_offsets_with_heading:
        own_offset = rotate_about_z(own_offset, formation_heading_rad)
        nb_offsets = rotate_about_z(nb_offsets, formation_heading_rad)
    target = consensus_reference(
        own_offset,
        [n.pos_enu_m for n in neighbours],
        [n.vel_enu_mps for n in neighbours],
        [n.acc_enu_mps2 for n in neighbours],
        nb_offsets,
        neighbour_upstream=np.array([n.upstream for n in neighbours], dtype=bool),
        leader_reference=reference,
        leader_neighbour_weight=config.leader_neighbour_weight,
    )
    if reference is None:
        law = ControlLaw.SLIDING_MODE
        acc = sliding_mode_acceleration(pos_enu_m, vel_enu_mps, target, config.formation)
    else:
        law = ControlLaw.BACKSTEPPING
        acc = backstepping_acceleration(pos_enu_m, vel_enu_mps, target, config.position)
    acc = limit_acceleration(acc, config.acceleration)
    euler, thrust = attitude_from_acceleration(acc, yaw_setpoint_rad, config.thrust)
    achieved = acceleration_from_attitude(euler, thrust, config.thrust.mass_kg, config.thrust.gravity_mps2)
    return ControlOutput(euler, float(thrust), achieved, target, law)
