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

from dataclasses import dataclass

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]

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


def euler_ned_from_paper(euler_paper_rad: ArrayLike) -> FloatArray:
    """Map the paper's ENU/FLU Euler angles ``[φ, θ, ψ]`` to MAVLink NED/FRD ``[roll, pitch, yaw]``."""
    euler = np.asarray(euler_paper_rad, dtype=float)
    ned = euler * _PITCH_YAW_SIGN
    ned[..., 2] = wrap_angle(np.pi / 2.0 - euler[..., 2])
    return ned


def euler_paper_from_ned(euler_ned_rad: ArrayLike) -> FloatArray:
    """Map MAVLink NED/FRD ``[roll, pitch, yaw]`` to the paper's ENU/FLU Euler angles ``[φ, θ, ψ]``."""
    euler = np.asarray(euler_ned_rad, dtype=float)
    paper = euler * _PITCH_YAW_SIGN
    paper[..., 2] = wrap_angle(np.pi / 2.0 - euler[..., 2])
    return paper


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


def quaternion_from_euler(euler_rad: ArrayLike) -> FloatArray:
    """Quaternion ``[w, x, y, z]`` from Z-Y-X Euler angles ``[roll, pitch, yaw]`` (any frame pair)."""
    euler = np.asarray(euler_rad, dtype=float)
    rotation = Rotation.from_euler("ZYX", euler[..., ::-1])
    return rotation.as_quat(scalar_first=True, canonical=True)


def euler_from_quaternion(q_wxyz: ArrayLike) -> FloatArray:
    """Z-Y-X Euler angles ``[roll, pitch, yaw]`` from a quaternion ``[w, x, y, z]``.

    The quaternion is normalised first; callers that must reject non-unit input check
    :func:`is_unit_quaternion` before calling. At pitch ±90° roll and yaw are not separable; scipy
    then sets roll to zero and warns. A vehicle can be there, so that is a result, not a warning.
    """
    rotation = Rotation.from_quat(np.asarray(q_wxyz, dtype=float), scalar_first=True)
    return rotation.as_euler("ZYX", suppress_warnings=True)[..., ::-1]


def is_unit_quaternion(q_wxyz: ArrayLike, tolerance: float = 1e-3) -> bool:
    """True when every component is finite and the norm is within ``tolerance`` of one."""
    q = np.asarray(q_wxyz, dtype=float)
    return bool(np.all(np.isfinite(q)) and abs(float(np.linalg.norm(q)) - 1.0) <= tolerance)


def quaternion_ned_from_paper(euler_paper_rad: ArrayLike) -> FloatArray:
    """The MAVLink NED/FRD attitude quaternion of a vehicle whose paper attitude is ``[φ, θ, ψ]``."""
    return quaternion_from_euler(euler_ned_from_paper(euler_paper_rad))


def euler_paper_from_quaternion_ned(q_wxyz: ArrayLike) -> FloatArray:
    """The paper's ``[φ, θ, ψ]`` from a MAVLink NED/FRD attitude quaternion."""
    return euler_paper_from_ned(euler_from_quaternion(q_wxyz))


@dataclass(frozen=True)
class GeoPoint:
    """A WGS84 point: latitude and longitude in degrees, altitude in metres above the ellipsoid."""

    lat_deg: float
    lon_deg: float
    alt_m: float


def geodetic_from_local_ned(pos_ned_m: ArrayLike, home: GeoPoint) -> FloatArray:
    """WGS84 ``[lat_deg, lon_deg, alt_m]`` of local NED positions around ``home`` (exact ellipsoid)."""
    pos = np.asarray(pos_ned_m, dtype=float)
    lat, lon, alt = pymap3d.ned2geodetic(
        pos[..., 0], pos[..., 1], pos[..., 2], home.lat_deg, home.lon_deg, home.alt_m
    )
    return np.stack([np.asarray(lat), np.asarray(lon), np.asarray(alt)], axis=-1)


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
    return np.clip(np.asarray(thrust_n, dtype=float) / max_thrust_n, 0.0, 1.0)


def thrust_newtons(normalised: ArrayLike, max_thrust_n: float) -> FloatArray:
    """Collective thrust in newtons from a 0..1 normalised thrust (inputs outside are clipped)."""
    if not max_thrust_n > 0.0:
        raise ValueError(f"maximum thrust must be positive, got {max_thrust_n} N")
    return np.clip(np.asarray(normalised, dtype=float), 0.0, 1.0) * max_thrust_n
