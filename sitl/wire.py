"""The fleet's telemetry in MAVLink wire units, converted for all vehicles at once.

The Fleet reports the paper's frame (ENU world, FLU body, Euler angles and Euler-angle rates, SI
units). MAVLink wants NED/FRD, body rates, quaternions, WGS84 integers, centimetres per second and
centi-degrees. Converting per message in Python would dominate the step time for a large swarm,
so :class:`WireState` converts every vehicle at once with numpy (through ``protocols.frames``, the
only module that knows the frame rules), each field at most once per control period and only
if a message due in that period reads it, and hands the endpoints plain Python lists, one row per
vehicle, ready to be packed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from protocols import frames

_PWM_MIN = 1000
_PWM_SPAN = 1000


@dataclass(frozen=True)
class Homes:
    """The EKF origin and each vehicle's home in wire units, fixed at start-up.

    ArduPilot keeps two points a GCS reads: the EKF origin (GPS_GLOBAL_ORIGIN), the WGS84 point
    where LOCAL_POSITION_NED is zero, and the home (HOME_POSITION), where the vehicle started and
    where RTL takes it. Every simulated vehicle shares one local frame whose origin is the world's
    home, and starts at its own point of that frame; RTL flies back above that point.

    Attributes:
        origin: the world's home, the origin of the local NED frame.
        origin_lat_e7, origin_lon_e7: the origin in 1e-7 degrees.
        origin_alt_mm: the origin's altitude, millimetres.
        lat_e7, lon_e7, alt_mm: each vehicle's start point in WGS84, as the origin's fields.
        pos_ned_m: each vehicle's start point in the local NED frame, metres.
    """

    origin: frames.GeoPoint
    origin_lat_e7: int
    origin_lon_e7: int
    origin_alt_mm: int
    lat_e7: list[int]
    lon_e7: list[int]
    alt_mm: list[int]
    pos_ned_m: list[list[float]]


def homes_at(origin: frames.GeoPoint, start_pos_enu_m: ArrayLike) -> Homes:
    """The :class:`Homes` of vehicles starting at ``start_pos_enu_m`` ((N, 3) ENU metres)."""
    pos_ned = frames.enu_to_ned(np.asarray(start_pos_enu_m, dtype=float).reshape(-1, 3))
    geodetic = frames.geodetic_from_local_ned(pos_ned, origin)
    return Homes(
        origin=origin,
        origin_lat_e7=round(origin.lat_deg * 1e7),
        origin_lon_e7=round(origin.lon_deg * 1e7),
        origin_alt_mm=round(origin.alt_m * 1000.0),
        lat_e7=np.rint(geodetic[:, 0] * 1e7).astype(np.int64).tolist(),
        lon_e7=np.rint(geodetic[:, 1] * 1e7).astype(np.int64).tolist(),
        alt_mm=np.rint(geodetic[:, 2] * 1000.0).astype(np.int64).tolist(),
        pos_ned_m=pos_ned.tolist(),
    )


class WireState:
    """One control period's telemetry for N vehicles in MAVLink units; row i is vehicle index i.

    Read-only. Each group of fields is converted for all vehicles the first time a message of the
    period needs it, and kept: a field that no message due this period reads (the quaternion and
    WGS84 position at their default 10 Hz, the wind, GPS course) costs nothing.

    Args:
        telemetry: the fleet's ``FleetTelemetry`` (paper frame, SI units), N rows.
        homes: the origin of the local NED frame (the world's home) and every vehicle's home.
        omega_max_rad_s: each vehicle's rotor speed limit in rad/s (scalar or N values), the PWM
            full scale of SERVO_OUTPUT_RAW.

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
        homes: the EKF origin and the vehicles' homes (GPS_GLOBAL_ORIGIN, HOME_POSITION).
    """

    def __init__(self, telemetry: Any, homes: Homes, omega_max_rad_s: ArrayLike) -> None:
        self._telemetry = telemetry
        self._home = homes.origin
        self._omega_max_rad_s = omega_max_rad_s
        self.homes = homes
        self.t_us = int(telemetry.t_us)
        self.time_boot_ms = self.t_us // 1000

    # ---- attitude ------------------------------------------------------------------------------

    @cached_property
    def _euler_ned(self) -> np.ndarray:
        return frames.euler_ned_from_paper(self._telemetry.euler_rad)

    @cached_property
    def euler_ned_rad(self) -> list[list[float]]:
        return self._euler_ned.tolist()

    @cached_property
    def body_rates_rad_s(self) -> list[list[float]]:
        rates_ned = frames.euler_rates_ned_from_paper(self._telemetry.euler_rates_rad_s)
        return frames.body_rates_from_euler_rates(self._euler_ned, rates_ned).tolist()

    @cached_property
    def quaternion_ned(self) -> list[list[float]]:
        return frames.quaternion_from_euler(self._euler_ned).tolist()

    @cached_property
    def heading_cdeg(self) -> list[int]:
        return _centidegrees(self._euler_ned[:, 2]).tolist()

    # ---- position and velocity -----------------------------------------------------------------

    @cached_property
    def _pos_ned(self) -> np.ndarray:
        return frames.enu_to_ned(self._telemetry.pos_enu_m)

    @cached_property
    def _vel_ned(self) -> np.ndarray:
        return frames.enu_to_ned(self._telemetry.vel_enu_mps)

    @cached_property
    def _geodetic(self) -> np.ndarray:
        return frames.geodetic_from_local_ned(self._pos_ned, self._home)

    @cached_property
    def pos_ned_m(self) -> list[list[float]]:
        return self._pos_ned.tolist()

    @cached_property
    def vel_ned_mps(self) -> list[list[float]]:
        return self._vel_ned.tolist()

    @cached_property
    def lat_e7(self) -> list[int]:
        return np.rint(self._geodetic[:, 0] * 1e7).astype(np.int64).tolist()

    @cached_property
    def lon_e7(self) -> list[int]:
        return np.rint(self._geodetic[:, 1] * 1e7).astype(np.int64).tolist()

    @cached_property
    def alt_mm(self) -> list[int]:
        return np.rint(self._geodetic[:, 2] * 1000.0).astype(np.int64).tolist()

    @cached_property
    def relative_alt_mm(self) -> list[int]:
        return np.rint(-self._pos_ned[:, 2] * 1000.0).astype(np.int64).tolist()

    @cached_property
    def vel_ned_cms(self) -> list[list[int]]:
        return np.rint(self._vel_ned * 100.0).astype(np.int64).tolist()

    @cached_property
    def ground_speed_cms(self) -> list[int]:
        vel = self._vel_ned
        return np.rint(np.hypot(vel[:, 0], vel[:, 1]) * 100.0).astype(np.int64).tolist()

    @cached_property
    def course_cdeg(self) -> list[int]:
        vel = self._vel_ned
        return _centidegrees(np.arctan2(vel[:, 1], vel[:, 0])).tolist()

    # ---- motors and wind -----------------------------------------------------------------------

    @cached_property
    def servo_pwm(self) -> list[list[int]]:
        omega_max = np.asarray(self._omega_max_rad_s, dtype=float)
        if omega_max.ndim:  # one limit per vehicle: divides that vehicle's row
            omega_max = omega_max.reshape(-1, 1)
        rotor_fraction = np.asarray(self._telemetry.rotor_speed_rad_s, dtype=float) / omega_max
        # np.clip(·, 0, 1) through the ufuncs themselves: the same values, without clip's wrappers.
        fraction = np.minimum(np.maximum(rotor_fraction, 0.0), 1.0)
        return (_PWM_MIN + np.rint(_PWM_SPAN * fraction).astype(np.int64)).tolist()

    @cached_property
    def _wind_ned(self) -> np.ndarray:
        return frames.enu_to_ned(self._telemetry.wind_enu_mps)

    @cached_property
    def wind_speed_mps(self) -> list[float]:
        return np.hypot(self._wind_ned[:, 0], self._wind_ned[:, 1]).tolist()

    @cached_property
    def wind_direction_deg(self) -> list[float]:
        wind = self._wind_ned
        from_deg = np.rad2deg(np.arctan2(-wind[:, 1], -wind[:, 0])) % 360.0
        return np.where(np.hypot(wind[:, 0], wind[:, 1]) > 0.0, from_deg, 0.0).tolist()  # calm: 0

    @cached_property
    def wind_speed_z_mps(self) -> list[float]:
        return self._wind_ned[:, 2].tolist()

    # ---- state ---------------------------------------------------------------------------------

    @cached_property
    def armed(self) -> list[bool]:
        return np.asarray(self._telemetry.armed, dtype=bool).tolist()

    @cached_property
    def custom_mode(self) -> list[int]:
        return np.asarray(self._telemetry.mode, dtype=np.int64).tolist()

    @cached_property
    def landed_state(self) -> list[int]:
        return np.asarray(self._telemetry.landed_state, dtype=np.int64).tolist()

    @cached_property
    def crashed(self) -> list[bool]:
        return np.asarray(self._telemetry.crashed, dtype=bool).tolist()


def _centidegrees(angle_rad: np.ndarray) -> np.ndarray:
    """Angles as integer centi-degrees in [0, 36000)."""
    return np.rint(np.rad2deg(angle_rad) * 100.0).astype(np.int64) % 36000


def wire_state(telemetry: Any, homes: Homes, omega_max_rad_s: ArrayLike) -> WireState:
    """The :class:`WireState` of a ``FleetTelemetry`` (ARCHITECTURE.md), converted as it is read."""
    return WireState(telemetry, homes, omega_max_rad_s)
