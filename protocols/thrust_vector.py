"""What an attitude-and-thrust setpoint means for a quadrotor: the map between acceleration and
(attitude, collective thrust), shared by the GCS (which commands accelerations) and the SITL's
onboard position hold.

A quadrotor's thrust acts along its body z axis, so in the paper's ENU/FLU frame a collective
thrust ``U1`` at attitude ``[φ, θ, ψ]`` accelerates the vehicle by ``(U1/m)·[Ux, Uy, Uz] − g·e_z``
with ``Ux = cφ sθ cψ + sφ sψ``, ``Uy = cφ sθ sψ − sφ cψ``, ``Uz = cφ cθ`` (Eq. 11 as corrected).
Inverting it for a wanted acceleration and yaw gives DESIGN.md's
``φd = asin(Ux sψ − Uy cψ)`` and ``θd = atan2(Ux cψ + Uy sψ, Uz)``.

We invert the full thrust vector ``f = m (a + g e_z)`` rather than the paper's
``U1 = m (g + z̈d) / (cφ cθ)`` with the *current* angles: both agree once the attitude has been
reached, but the full vector produces the commanded acceleration without a dependence on the
attitude loop's transient, and it makes tilt and thrust limiting a property of one vector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
Vector3 = tuple[float, float, float]


@dataclass(frozen=True)
class ThrustLimits:
    """Limits applied when turning an acceleration into a setpoint.

    Attributes:
        mass_kg: vehicle mass.
        max_thrust_n: the most collective thrust the motors can give.
        max_tilt_rad: the largest angle allowed between the thrust axis and the vertical.
        min_thrust_fraction: the least thrust, as a fraction of the weight, ever commanded in flight,
            so that a large downward demand never flips the vehicle or idles the motors.
        gravity_mps2: local gravity.
    """

    mass_kg: float
    max_thrust_n: float
    max_tilt_rad: float
    min_thrust_fraction: float = 0.1
    gravity_mps2: float = 9.81


def acceleration_from_attitude(
    euler_rad: ArrayLike, thrust_n: ArrayLike, mass_kg: float, gravity_mps2: float = 9.81
) -> FloatArray:
    """ENU acceleration produced by collective thrust ``thrust_n`` at paper attitude ``[φ, θ, ψ]``."""
    euler = np.asarray(euler_rad, dtype=float)
    if euler.shape == (3,) and np.ndim(thrust_n) == 0:
        roll, pitch, yaw = euler.tolist()
        return np.array(acceleration_of_attitude((roll, pitch, yaw), float(thrust_n), mass_kg, gravity_mps2))
    roll, pitch, yaw = euler[..., 0], euler[..., 1], euler[..., 2]
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    axis = np.stack([cr * sp * cy + sr * sy, cr * sp * sy - sr * cy, cr * cp], axis=-1)
    acc = axis * (np.asarray(thrust_n, dtype=float) / mass_kg)[..., None]
    acc[..., 2] -= gravity_mps2
    return acc


def acceleration_of_attitude(
    euler_rad: Vector3, thrust_n: float, mass_kg: float, gravity_mps2: float = 9.81
) -> Vector3:
    """:func:`acceleration_from_attitude` for one vehicle, on floats (paper frame in, ENU m/s² out)."""
    roll, pitch, yaw = euler_rad
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    per_kg = thrust_n / mass_kg
    return (
        (cr * sp * cy + sr * sy) * per_kg,
        (cr * sp * sy - sr * cy) * per_kg,
        cr * cp * per_kg - gravity_mps2,
    )


def attitude_from_acceleration(
    acc_enu_mps2: ArrayLike, yaw_rad: ArrayLike, limits: ThrustLimits
) -> tuple[FloatArray, FloatArray]:
    """Attitude ``[φ, θ, ψ]`` and collective thrust in newtons that produce ``acc_enu_mps2``.

    The thrust vector ``m (a + g e_z)`` is limited in this order: its vertical part to at least
    ``min_thrust_fraction`` of the weight, its tilt to ``max_tilt_rad`` (the horizontal part is
    shortened, the vertical kept, so altitude has priority over position), its length to
    ``max_thrust_n``.

    Returns:
        ``(euler_rad, thrust_n)`` with shapes ``(..., 3)`` and ``(...)``.
    """
    acc = np.asarray(acc_enu_mps2, dtype=float)
    yaw = np.asarray(yaw_rad, dtype=float)
    if acc.shape == (3,) and yaw.shape == ():
        euler_one, thrust_one = attitude_of_acceleration(*acc.tolist(), float(yaw), limits)
        return np.array(euler_one), np.float64(thrust_one)
    force = limits.mass_kg * acc
    force[..., 2] += limits.mass_kg * limits.gravity_mps2
    min_vertical = limits.min_thrust_fraction * limits.mass_kg * limits.gravity_mps2
    force[..., 2] = np.maximum(force[..., 2], min_vertical)
    horizontal = np.linalg.norm(force[..., :2], axis=-1)
    max_horizontal = force[..., 2] * np.tan(limits.max_tilt_rad)
    scale = np.where(horizontal > max_horizontal, max_horizontal / np.maximum(horizontal, 1e-12), 1.0)
    force[..., :2] *= scale[..., None]
    thrust = np.linalg.norm(force, axis=-1)
    axis = force / thrust[..., None]
    cy, sy = np.cos(yaw), np.sin(yaw)
    roll = np.arcsin(np.clip(axis[..., 0] * sy - axis[..., 1] * cy, -1.0, 1.0))
    pitch = np.arctan2(axis[..., 0] * cy + axis[..., 1] * sy, axis[..., 2])
    euler = np.stack([roll, pitch, np.broadcast_to(yaw, roll.shape)], axis=-1)
    return euler, np.minimum(thrust, limits.max_thrust_n)


def attitude_of_acceleration(
    ax_mps2: float, ay_mps2: float, az_mps2: float, yaw_rad: float, limits: ThrustLimits
) -> tuple[Vector3, float]:
    """:func:`attitude_from_acceleration` for one vehicle, on floats: ``((φ, θ, ψ), thrust_n)``."""
    mass, gravity = limits.mass_kg, limits.gravity_mps2
    fx, fy = mass * ax_mps2, mass * ay_mps2
    fz = max(mass * az_mps2 + mass * gravity, limits.min_thrust_fraction * mass * gravity)
    horizontal = math.hypot(fx, fy)
    max_horizontal = fz * math.tan(limits.max_tilt_rad)
    if horizontal > max_horizontal:
        scale = max_horizontal / max(horizontal, 1e-12)
        fx, fy = fx * scale, fy * scale
    thrust = math.sqrt(fx * fx + fy * fy + fz * fz)
    ux, uy, uz = fx / thrust, fy / thrust, fz / thrust
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    roll = math.asin(min(max(ux * sy - uy * cy, -1.0), 1.0))
    pitch = math.atan2(ux * cy + uy * sy, uz)
    return (roll, pitch, yaw_rad), min(thrust, limits.max_thrust_n)
