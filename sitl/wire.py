"""The fleet's telemetry in MAVLink wire units, converted for all vehicles at once.

The Fleet reports the paper's frame (ENU world, FLU body, Euler angles and Euler-angle rates, SI
units). MAVLink wants NED/FRD, body rates, quaternions, WGS84 integers, centimetres per second and
centi-degrees. Converting per message in Python would dominate the step time for a large swarm,
so :func:`wire_state` converts every vehicle once per control period with numpy (through
``protocols.frames``, the only module that knows the frame rules) and hands the endpoints plain
Python lists, one row per vehicle, ready to be packed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from protocols import frames

_PWM_MIN = 1000
_PWM_SPAN = 1000


@dataclass(frozen=True)
class WireState:
    """One control period's telemetry for N vehicles in MAVLink units; row i is vehicle index i.

    Attributes:
        t_us: simulated time in microseconds.
        time_boot_ms: ``t_us // 1000``, the time field of every message.
        euler_ned_rad: ``[roll, pitch, yaw]`` NED/FRD, radians.
        body_rates_rad_s: FRD body rates ``[p, q, r]``, rad/s.
        quaternion_ned: NED/FRD attitude ``[w, x, y, z]``.
        pos_ned_m: local position NED relative to home, metres.
        vel_ned_mps: velocity NED, m/s.
        lat_e7, lon_e7: WGS84 position in 1e-7 degrees.
        alt_mm: altitude above mean sea level (home altitude + height), millimetres.
        relative_alt_mm: height above home, millimetres.
        vel_ned_cms: velocity NED in cm/s (integers).
        ground_speed_cms: horizontal speed, cm/s.
        heading_cdeg: yaw as 0..35999 centi-degrees (GLOBAL_POSITION_INT ``hdg``).
        course_cdeg: course over ground as 0..35999 centi-degrees (GPS_RAW_INT ``cog``).
        servo_pwm: rotor outputs as PWM ``1000 + 1000·ω/ω_max``, four per vehicle.
        wind_direction_deg: direction the wind comes from, 0..360 degrees clockwise from north.
        wind_speed_mps: horizontal wind speed, m/s.
        wind_speed_z_mps: vertical wind, m/s, positive down (NED, as ArduPilot reports it).
        armed: whether each vehicle is armed.
        custom_mode: each vehicle's ``CopterMode`` number.
        landed_state: MAV_LANDED_STATE numbers.
        crashed: whether each vehicle has crashed.
        home_lat_e7, home_lon_e7, home_alt_mm: the home position (HOME_POSITION).
    """

    t_us: int
    time_boot_ms: int
    euler_ned_rad: list[list[float]]
    body_rates_rad_s: list[list[float]]
    quaternion_ned: list[list[float]]
    pos_ned_m: list[list[float]]
    vel_ned_mps: list[list[float]]
    lat_e7: list[int]
    lon_e7: list[int]
    alt_mm: list[int]
    relative_alt_mm: list[int]
    vel_ned_cms: list[list[int]]
    ground_speed_cms: list[int]
    heading_cdeg: list[int]
    course_cdeg: list[int]
    servo_pwm: list[list[int]]
    wind_direction_deg: list[float]
    wind_speed_mps: list[float]
    wind_speed_z_mps: list[float]
    armed: list[bool]
    custom_mode: list[int]
    landed_state: list[int]
    crashed: list[bool]
    home_lat_e7: int
    home_lon_e7: int
    home_alt_mm: int


def _centidegrees(angle_rad: np.ndarray) -> np.ndarray:
    """Angles as integer centi-degrees in [0, 36000)."""
    return np.rint(np.rad2deg(angle_rad) * 100.0).astype(np.int64) % 36000


def wire_state(telemetry: Any, home: frames.GeoPoint, omega_max_rad_s: ArrayLike) -> WireState:
    """Convert a ``FleetTelemetry`` (ARCHITECTURE.md) to MAVLink units for every vehicle.

    Args:
        telemetry: the fleet's telemetry (paper frame, SI units), N rows.
        home: the world's home, the origin of the local NED frame.
        omega_max_rad_s: each vehicle's rotor speed limit in rad/s (scalar or N values), the
            PWM full scale of SERVO_OUTPUT_RAW.
    """
    euler_ned = frames.euler_ned_from_paper(telemetry.euler_rad)
    rates_ned = frames.euler_rates_ned_from_paper(telemetry.euler_rates_rad_s)
    body_rates = frames.body_rates_from_euler_rates(euler_ned, rates_ned)
    quaternion = frames.quaternion_from_euler(euler_ned)
    pos_ned = frames.enu_to_ned(telemetry.pos_enu_m)
    vel_ned = frames.enu_to_ned(telemetry.vel_enu_mps)
    geodetic = frames.geodetic_from_local_ned(pos_ned, home)
    ground_speed = np.hypot(vel_ned[:, 0], vel_ned[:, 1])
    rotor_fraction = np.asarray(telemetry.rotor_speed_rad_s, dtype=float) / np.reshape(
        np.asarray(omega_max_rad_s, dtype=float), (-1, 1)
    )
    pwm = _PWM_MIN + np.rint(_PWM_SPAN * np.clip(rotor_fraction, 0.0, 1.0)).astype(np.int64)
    wind_ned = frames.enu_to_ned(telemetry.wind_enu_mps)
    wind_speed = np.hypot(wind_ned[:, 0], wind_ned[:, 1])
    wind_from_deg = np.rad2deg(np.arctan2(-wind_ned[:, 1], -wind_ned[:, 0])) % 360.0  # calm: 0
    t_us = int(telemetry.t_us)
    return WireState(
        t_us=t_us,
        time_boot_ms=t_us // 1000,
        euler_ned_rad=euler_ned.tolist(),
        body_rates_rad_s=body_rates.tolist(),
        quaternion_ned=quaternion.tolist(),
        pos_ned_m=pos_ned.tolist(),
        vel_ned_mps=vel_ned.tolist(),
        lat_e7=np.rint(geodetic[:, 0] * 1e7).astype(np.int64).tolist(),
        lon_e7=np.rint(geodetic[:, 1] * 1e7).astype(np.int64).tolist(),
        alt_mm=np.rint(geodetic[:, 2] * 1000.0).astype(np.int64).tolist(),
        relative_alt_mm=np.rint(-pos_ned[:, 2] * 1000.0).astype(np.int64).tolist(),
        vel_ned_cms=np.rint(vel_ned * 100.0).astype(np.int64).tolist(),
        ground_speed_cms=np.rint(ground_speed * 100.0).astype(np.int64).tolist(),
        heading_cdeg=_centidegrees(euler_ned[:, 2]).tolist(),
        course_cdeg=_centidegrees(np.arctan2(vel_ned[:, 1], vel_ned[:, 0])).tolist(),
        servo_pwm=pwm.tolist(),
        wind_direction_deg=np.where(wind_speed > 0.0, wind_from_deg, 0.0).tolist(),
        wind_speed_mps=wind_speed.tolist(),
        wind_speed_z_mps=wind_ned[:, 2].tolist(),
        armed=np.asarray(telemetry.armed, dtype=bool).tolist(),
        custom_mode=np.asarray(telemetry.mode, dtype=np.int64).tolist(),
        landed_state=np.asarray(telemetry.landed_state, dtype=np.int64).tolist(),
        crashed=np.asarray(telemetry.crashed, dtype=bool).tolist(),
        home_lat_e7=round(home.lat_deg * 1e7),
        home_lon_e7=round(home.lon_deg * 1e7),
        home_alt_mm=round(home.alt_m * 1000.0),
    )
