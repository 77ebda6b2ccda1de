"""Frames and units: the one module that knows ENU vs NED, the quaternion order and thrust scaling.

Conventions (see DESIGN.md, "Conventions"):

* The mission frame and the paper's model are ENU: x east, y north, z up, metres. The paper's body
  frame is forward-left-up (FLU): with yaw ψ = 0 the nose points east, and a positive pitch θ
  accelerates the vehicle along +x.
* MAVLink is NED (x north, y east, z down) with a forward-right-down (FRD) body: yaw 0 faces
  north and a positive pitch is nose up, so on the wire yaw 0 and pitch −5° accelerate north.
* Quaternions are ``[w, x, y, z]`` (MAVLink's order) everywhere outside scipy.
* Euler angles are the aerospace Z-Y-X sequence (yaw, then pitch, then roll), in radians. Files
  carry degrees; convert at the file boundary with ``numpy.deg2rad``.

The mapping between the two attitude conventions is exact, not a small-angle approximation:
``R_ned_frd = T · R_enu_flu · B`` with ``T`` the ENU→NED axis swap and ``B = diag(1, −1, −1)``,
which in Euler angles is ``roll_ned = φ``, ``pitch_ned = −θ``, ``yaw_ned = π/2 − ψ``.

All functions accept arrays with the vector on the last axis, so a whole swarm converts at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
Vector3 = tuple[float, float, float]

_ENU_NED_SWAP = np.array([1, 0, 2])
_ENU_NED_SIGN = np.array([1.0, 1.0, -1.0])
_PITCH_YAW_SIGN = np.array([1.0, -1.0, -1.0])


def wrap_angle(angle_rad: ArrayLike) -> FloatArray:
    """Wrap angles to [−π, π) so that yaw errors take the short way round."""
    wrapped = (np.asarray(angle_rad, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
    # Just below −π the modulo can round up to 2π; fold that one value back into the range.
    return np.where(wrapped >= np.pi, wrapped - 2.0 * np.pi, wrapped)


def enu_to_ned(vec_enu: ArrayLike) -> FloatArray:
    """Convert positions, velocities or accelerations from ENU to NED (last axis of length 3)."""
    vec = np.asarray(vec_enu, dtype=float)
    return vec[..., _ENU_NED_SWAP] * _ENU_NED_SIGN


def ned_to_enu(vec_ned: ArrayLike) -> FloatArray:
    """Convert positions, velocities or accelerations from NED to ENU (the swap is its own inverse)."""
    return enu_to_ned(vec_ned)


def _wrap_one(angle_rad: float) -> float:
    """:func:`wrap_angle` of one float (the per-message case), with :mod:`math`'s float modulo."""
    wrapped = (angle_rad + math.pi) % (2.0 * math.pi) - math.pi
    return wrapped - 2.0 * math.pi if wrapped >= math.pi else wrapped


def _flip_pitch_yaw(euler_rad: ArrayLike) -> FloatArray:
    """``[a, −b, wrap(π/2 − c)]``: the map between paper and NED Euler angles, its own inverse.

    One vector (a message, a setpoint) is mapped with floats, many with numpy.
    """
    euler = np.asarray(euler_rad, dtype=float)
    if euler.shape == (3,):
        return np.array(euler_paper_from_ned_floats(*euler.tolist()))
    mapped = euler * _PITCH_YAW_SIGN
    mapped[..., 2] = wrap_angle(np.pi / 2.0 - euler[..., 2])
    return mapped


def euler_paper_from_ned_floats(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Vector3:
    """:func:`euler_paper_from_ned` of one attitude given as floats (a received ATTITUDE message).

    The map is its own inverse, so it also takes paper angles to NED ones.
    """
    return (roll_rad, -pitch_rad, _wrap_one(math.pi / 2.0 - yaw_rad))


def enu_from_ned_floats(north: float, east: float, down: float) -> Vector3:
    """:func:`ned_to_enu` of one vector given as floats (a received LOCAL_POSITION_NED message)."""
    return (east, north, -down)


def euler_ned_from_paper(euler_paper_rad: ArrayLike) -> FloatArray:
    """Map the paper's ENU/FLU Euler angles ``[φ, θ, ψ]`` to MAVLink NED/FRD ``[roll, pitch, yaw]``."""
    return _flip_pitch_yaw(euler_paper_rad)


def euler_paper_from_ned(euler_ned_rad: ArrayLike) -> FloatArray:
    """Map MAVLink NED/FRD ``[roll, pitch, yaw]`` to the paper's ENU/FLU Euler angles ``[φ, θ, ψ]``."""
    return _flip_pitch_yaw(euler_ned_rad)


def euler_rates_ned_from_paper(euler_rates_paper: ArrayLike) -> FloatArray:
    """Map Euler-angle rates ``[φ̇, θ̇, ψ̇]`` (paper) to NED/FRD Euler-angle rates (pitch and yaw flip)."""
    return np.asarray(euler_rates_paper, dtype=float) * _PITCH_YAW_SIGN


def euler_rates_paper_from_ned(euler_rates_ned: ArrayLike) -> FloatArray:
    """Map NED/FRD Euler-angle rates to the paper's ``[φ̇, θ̇, ψ̇]`` (the flip is its own inverse)."""
    return euler_rates_ned_from_paper(euler_rates_ned)


def body_rates_from_euler_rates(euler_rad: ArrayLike, euler_rates: ArrayLike) -> FloatArray:
    """Body angular rates ``[p, q, r]`` from Z-Y-X Euler angles and their rates (same frame pair).

    MAVLink's ATTITUDE carries body rates; the paper's state carries Euler-angle rates. They agree
    only near level flight, so the endpoint converts with the exact kinematics.
    """
    euler = np.asarray(euler_rad, dtype=float)
    rates = np.asarray(euler_rates, dtype=float)
    roll, pitch = euler[..., 0], euler[..., 1]
    roll_rate, pitch_rate, yaw_rate = rates[..., 0], rates[..., 1], rates[..., 2]
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    return np.stack(
        [
            roll_rate - yaw_rate * sp,
            pitch_rate * cr + yaw_rate * cp * sr,
            -pitch_rate * sr + yaw_rate * cp * cr,
        ],
        axis=-1,
    )


def _zyx_quaternion(cos_half: Sequence[Any], sin_half: Sequence[Any]) -> tuple[Any, ...]:
    """``q_z(yaw)·q_y(pitch)·q_x(roll)`` from the cosines and sines of the half angles.

    The three entries of each sequence (roll, pitch, yaw) are floats or equally shaped arrays.
    """
    cr, cp, cy = cos_half
    sr, sp, sy = sin_half
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quaternion_from_euler(euler_rad: ArrayLike) -> FloatArray:
    """Quaternion ``[w, x, y, z]`` from Z-Y-X Euler angles ``[roll, pitch, yaw]`` (any frame pair).

    The result is canonical (scipy's rule): ``w >= 0``, and when ``w == 0`` the first non-zero
    component is positive. One vector (the per-setpoint case) is converted with :mod:`math`, many
    at once with numpy; both evaluate the same closed form.
    """
    euler = np.asarray(euler_rad, dtype=float)
    if euler.shape == (3,):
        return np.array(_quaternion_floats(*euler.tolist()))
    half = 0.5 * euler
    c, s = np.cos(half), np.sin(half)
    q = np.stack(_zyx_quaternion(np.moveaxis(c, -1, 0), np.moveaxis(s, -1, 0)), axis=-1)
    lead = np.take_along_axis(q, np.argmax(q != 0.0, axis=-1)[..., None], axis=-1)
    return np.where(lead < 0.0, -q, q)


def _quaternion_floats(
    roll_rad: float, pitch_rad: float, yaw_rad: float
) -> tuple[float, float, float, float]:
    """:func:`quaternion_from_euler` of one attitude, with :mod:`math` (the same closed form)."""
    halves = (0.5 * roll_rad, 0.5 * pitch_rad, 0.5 * yaw_rad)
    q = _zyx_quaternion([math.cos(h) for h in halves], [math.sin(h) for h in halves])
    lead = next((c for c in q if c != 0.0), 1.0)
    return q if lead > 0.0 else (-q[0], -q[1], -q[2], -q[3])


# Beyond this |sin(pitch)| the roll and yaw formulas lose their arguments to rounding (both
# atan2 arguments scale with cos(pitch)); there only roll ± yaw is defined, and roll is set to 0.
_GIMBAL_LOCK_SIN = 1.0 - 1e-12


def euler_from_quaternion(q_wxyz: ArrayLike) -> FloatArray:
    """Z-Y-X Euler angles ``[roll, pitch, yaw]`` from a quaternion ``[w, x, y, z]``.

    The quaternion is normalised first; callers that must reject non-unit input check
    :func:`is_unit_quaternion` before calling. At pitch ±90° roll and yaw are not separable: roll
    is then set to zero and yaw carries the whole rotation about the vertical (as scipy does). A
    vehicle can be there, so that is a result, not a warning. Yaw lies in [−π, π]. One quaternion
    is converted with :func:`euler_from_quaternion_floats`, many at once with numpy.

    Raises:
        ValueError: a quaternion of zero norm.
    """
    q = np.asarray(q_wxyz, dtype=float)
    if q.shape == (4,):
        return np.array(euler_from_quaternion_floats(*q.tolist()))
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm == 0.0):
        raise ValueError("a zero-norm quaternion is not a rotation")
    w, x, y, z = np.moveaxis(q / norm, -1, 0)
    sin_pitch = np.clip(2.0 * (w * y - x * z), -1.0, 1.0)
    locked = np.abs(sin_pitch) >= _GIMBAL_LOCK_SIN
    roll = np.where(locked, 0.0, np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)))
    yaw = np.where(
        locked,
        wrap_angle(2.0 * np.arctan2(z, w)),
        np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    )
    pitch = np.where(locked, np.copysign(np.pi / 2.0, sin_pitch), np.arcsin(sin_pitch))
    return np.stack([roll, pitch, yaw], axis=-1)


def euler_from_quaternion_floats(w: float, x: float, y: float, z: float) -> Vector3:
    """:func:`euler_from_quaternion` of one quaternion given as floats (a received setpoint).

    The same closed forms and gimbal-lock rule as the array form, with :mod:`math`: one setpoint
    per vehicle per control period would otherwise pay numpy's per-call cost several times.

    Raises:
        ValueError: a quaternion of zero norm.
    """
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if norm == 0.0:
        raise ValueError("a zero-norm quaternion is not a rotation")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    sin_pitch = 2.0 * (w * y - x * z)
    if abs(sin_pitch) >= _GIMBAL_LOCK_SIN:
        return (0.0, math.copysign(math.pi / 2.0, sin_pitch), _wrap_one(2.0 * math.atan2(z, w)))
    return (
        math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        math.asin(sin_pitch),
        math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    )


def is_unit_quaternion(q_wxyz: ArrayLike, tolerance: float = 1e-3) -> bool:
    """True when every component is finite and the norm is within ``tolerance`` of one.

    One quaternion (a list or tuple of four numbers, as pymavlink decodes a setpoint's ``q``, or a
    (4,) array) is checked with floats, without numpy's per-call cost.
    """
    if isinstance(q_wxyz, list | tuple) and len(q_wxyz) == 4:
        components = [float(c) for c in q_wxyz]
    else:
        q = np.asarray(q_wxyz, dtype=float)
        if q.shape != (4,):
            return bool(np.all(np.isfinite(q)) and abs(float(np.linalg.norm(q)) - 1.0) <= tolerance)
        components = q.tolist()
    return all(math.isfinite(c) for c in components) and abs(math.hypot(*components) - 1.0) <= tolerance


def quaternion_ned_from_paper(euler_paper_rad: ArrayLike) -> FloatArray:
    """The MAVLink NED/FRD attitude quaternion of a vehicle whose paper attitude is ``[φ, θ, ψ]``."""
    return quaternion_from_euler(euler_ned_from_paper(euler_paper_rad))


def quaternion_ned_from_paper_floats(
    phi_rad: float, theta_rad: float, psi_rad: float
) -> tuple[float, float, float, float]:
    """:func:`quaternion_ned_from_paper` of one attitude given as floats (a setpoint), as floats."""
    return _quaternion_floats(*euler_paper_from_ned_floats(phi_rad, theta_rad, psi_rad))


def euler_paper_from_quaternion_ned(q_wxyz: ArrayLike) -> FloatArray:
    """The paper's ``[φ, θ, ψ]`` from a MAVLink NED/FRD attitude quaternion."""
    return euler_paper_from_ned(euler_from_quaternion(q_wxyz))


def euler_paper_from_quaternion_ned_floats(w: float, x: float, y: float, z: float) -> Vector3:
    """:func:`euler_paper_from_quaternion_ned` of one quaternion given as floats (a setpoint), as floats."""
    return euler_paper_from_ned_floats(*euler_from_quaternion_floats(w, x, y, z))


@dataclass(frozen=True)
class GeoPoint:
    """A WGS84 point: latitude and longitude in degrees, altitude in metres above the ellipsoid."""

    lat_deg: float
    lon_deg: float
    alt_m: float


# WGS84 (the ellipsoid pymap3d and MAVLink use).
_WGS84_A_M = 6378137.0
_WGS84_F = 1.0 / 298.257223563
_WGS84_B_M = _WGS84_A_M * (1.0 - _WGS84_F)
_WGS84_E2 = _WGS84_F * (2.0 - _WGS84_F)
_WGS84_EP2 = (_WGS84_A_M**2 - _WGS84_B_M**2) / _WGS84_B_M**2


@lru_cache(maxsize=16)
def _home_frame(home: GeoPoint) -> tuple[FloatArray, FloatArray]:
    """ECEF position of ``home`` (m) and the matrix taking local NED vectors to ECEF."""
    lat, lon = math.radians(home.lat_deg), math.radians(home.lon_deg)
    slat, clat, slon, clon = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    radius = _WGS84_A_M / math.sqrt(1.0 - _WGS84_E2 * slat * slat)
    origin = np.array(
        [
            (radius + home.alt_m) * clat * clon,
            (radius + home.alt_m) * clat * slon,
            (radius * (1.0 - _WGS84_E2) + home.alt_m) * slat,
        ]
    )
    # Columns: the ECEF directions of north, east and down at home.
    ned_to_ecef = np.array(
        [
            [-slat * clon, -slon, -clat * clon],
            [-slat * slon, clon, -clat * slon],
            [clat, 0.0, -slat],
        ]
    )
    return origin, ned_to_ecef


def geodetic_from_local_ned(pos_ned_m: ArrayLike, home: GeoPoint) -> FloatArray:
    """WGS84 ``[lat_deg, lon_deg, alt_m]`` of local NED positions around ``home`` (exact ellipsoid).

    Local NED → ECEF by the home frame's rotation, then ECEF → geodetic by Heikkinen's closed
    form (exact, no iteration; agrees with pymap3d to well under a millimetre), vectorised so
    that a whole swarm costs a few numpy calls once per control period.
    """
    origin, ned_to_ecef = _home_frame(home)
    ecef = np.asarray(pos_ned_m, dtype=float) @ ned_to_ecef.T + origin
    x, y, z = ecef[..., 0], ecef[..., 1], ecef[..., 2]
    a2, b2, e2 = _WGS84_A_M**2, _WGS84_B_M**2, _WGS84_E2
    p = np.hypot(x, y)
    big_f = 54.0 * b2 * z * z
    big_g = p * p + (1.0 - e2) * z * z - e2 * (a2 - b2)
    c = e2 * e2 * big_f * p * p / big_g**3
    s = np.cbrt(1.0 + c + np.sqrt(c * c + 2.0 * c))
    k = s + 1.0 + 1.0 / s
    big_p = big_f / (3.0 * k * k * big_g * big_g)
    q = np.sqrt(1.0 + 2.0 * e2 * e2 * big_p)
    r0 = -big_p * e2 * p / (1.0 + q) + np.sqrt(
        0.5 * a2 * (1.0 + 1.0 / q) - big_p * (1.0 - e2) * z * z / (q * (1.0 + q)) - 0.5 * big_p * p * p
    )
    u = np.hypot(p - e2 * r0, z)
    v = np.sqrt((p - e2 * r0) ** 2 + (1.0 - e2) * z * z)
    z0 = b2 * z / (_WGS84_A_M * v)
    alt = u * (1.0 - b2 / (_WGS84_A_M * v))
    lat = np.degrees(np.arctan2(z + _WGS84_EP2 * z0, p))
    lon = np.degrees(np.arctan2(y, x))
    return np.stack([lat, lon, alt], axis=-1)


def local_ned_from_geodetic(geodetic: ArrayLike, home: GeoPoint) -> FloatArray:
    """Local NED positions in metres of WGS84 ``[lat_deg, lon_deg, alt_m]`` around ``home``."""
    geo = np.asarray(geodetic, dtype=float)
    north, east, down = pymap3d.geodetic2ned(
        geo[..., 0], geo[..., 1], geo[..., 2], home.lat_deg, home.lon_deg, home.alt_m
    )
    return np.stack([np.asarray(north), np.asarray(east), np.asarray(down)], axis=-1)


def normalised_thrust(thrust_n: ArrayLike, max_thrust_n: float) -> FloatArray:
    """Collective thrust in newtons as the 0..1 fraction of the vehicle's maximum thrust.

    The result is clipped to [0, 1]: a controller asking for more than the vehicle can give gets
    the vehicle's maximum, which is what the motors would do anyway.
    """
    if not max_thrust_n > 0.0:
        raise ValueError(f"maximum thrust must be positive, got {max_thrust_n} N")
    if isinstance(thrust_n, float | int):  # one setpoint: floats, not numpy's per-call overhead
        return np.float64(min(max(thrust_n / max_thrust_n, 0.0), 1.0))
    return np.clip(np.asarray(thrust_n, dtype=float) / max_thrust_n, 0.0, 1.0)


def thrust_newtons(normalised: ArrayLike, max_thrust_n: float) -> FloatArray:
    """Collective thrust in newtons from a 0..1 normalised thrust (inputs outside are clipped)."""
    if not max_thrust_n > 0.0:
        raise ValueError(f"maximum thrust must be positive, got {max_thrust_n} N")
    if isinstance(normalised, float | int):  # one setpoint: floats, not numpy's per-call overhead
        return np.float64(min(max(float(normalised), 0.0), 1.0) * max_thrust_n)
    return np.clip(np.asarray(normalised, dtype=float), 0.0, 1.0) * max_thrust_n
