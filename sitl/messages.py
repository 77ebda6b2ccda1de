"""Outgoing MAVLink messages of a simulated vehicle, built from a :class:`~sitl.wire.WireState` row.

A streamed message's builder returns its fields in the pymavlink constructor's order (plain
data): the endpoint frames them straight into bytes (:meth:`protocols.mavlink_framing.Framer.frame_fields`)
without making a message object, the costliest part of sending one. :data:`TELEMETRY` maps the
streamed message names of ``protocols.mavlink_profile.DEFAULT_MESSAGE_RATES_HZ`` to their class
and builder, so a stream rate, a REQUEST_MESSAGE (:func:`build`, a message object) and a
REQUEST_DATA_STREAM all go through the same table. The other messages (STATUSTEXT,
AUTOPILOT_VERSION) are built as message objects.

No field here is copied from a received packet (a STATUSTEXT may quote one, cut to 50 ASCII
characters), so no value a peer sends can overflow a field's packing; the command handlers
range-check the one value a reply echoes (MESSAGE_INTERVAL's message id).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import SITL_PRODUCT_ID, SITL_VENDOR_ID
from sitl.wire import WireState

Fields = tuple[Any, ...]
"""A message's field values in its pymavlink constructor's order."""
FieldsBuilder = Callable[[WireState, int], Fields]

_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_AHRS
)
_CONTROL = (
    mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
# What a crash breaks: the vehicle can no longer stabilise or drive its motors, its attitude
# estimate is not to be trusted, and it cannot be armed again (its pre-arm check fails).
_BROKEN_BY_CRASH = (
    mavlink.MAV_SYS_STATUS_PREARM_CHECK
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS
)
_UINT16_UNKNOWN = 65535
_IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)
_GPS_DOP_X100 = 100
_GPS_SATELLITES = 12
_GUIDED_MODES = frozenset({4})  # CopterMode.GUIDED: the GCS steers the vehicle
_VEHICLE_CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
)
FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255  # 0.1.0, FIRMWARE_VERSION_TYPE_OFFICIAL


def heartbeat(w: WireState, i: int, critical: bool = False) -> Fields:
    """HEARTBEAT: ArduPilot Copter identity (so tools map modes), armed bit, mode and state.

    Args:
        w: the wire state.
        i: vehicle index.
        critical: True while a failsafe is active (system_status CRITICAL).
    """
    base_mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if w.custom_mode[i] in _GUIDED_MODES:
        base_mode |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    if w.armed[i]:
        base_mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    if w.crashed[i]:
        status = mavlink.MAV_STATE_EMERGENCY
    elif critical:
        status = mavlink.MAV_STATE_CRITICAL
    elif w.armed[i]:
        status = mavlink.MAV_STATE_ACTIVE
    else:
        status = mavlink.MAV_STATE_STANDBY
    return (
        mavlink.MAV_TYPE_QUADROTOR,
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode,
        w.custom_mode[i],
        status,
        3,
    )


def attitude(w: WireState, i: int) -> Fields:
    """ATTITUDE: NED/FRD Euler angles and FRD body rates."""
    roll, pitch, yaw = w.euler_ned_rad[i]
    p, q, r = w.body_rates_rad_s[i]
    return (w.time_boot_ms, roll, pitch, yaw, p, q, r)


def attitude_quaternion(w: WireState, i: int) -> Fields:
    """ATTITUDE_QUATERNION: NED/FRD quaternion ``[w, x, y, z]`` and FRD body rates."""
    q1, q2, q3, q4 = w.quaternion_ned[i]
    p, q, r = w.body_rates_rad_s[i]
    return (w.time_boot_ms, q1, q2, q3, q4, p, q, r, (0.0, 0.0, 0.0, 0.0))


def local_position_ned(w: WireState, i: int) -> Fields:
    """LOCAL_POSITION_NED: position relative to home and velocity, NED metres and m/s."""
    x, y, z = w.pos_ned_m[i]
    vx, vy, vz = w.vel_ned_mps[i]
    return (w.time_boot_ms, x, y, z, vx, vy, vz)


def global_position_int(w: WireState, i: int) -> Fields:
    """GLOBAL_POSITION_INT: WGS84 position, AMSL and relative altitude, NED velocity, heading."""
    vx, vy, vz = w.vel_ned_cms[i]
    return (
        w.time_boot_ms,
        w.lat_e7[i],
        w.lon_e7[i],
        w.alt_mm[i],
        w.relative_alt_mm[i],
        vx,
        vy,
        vz,
        w.heading_cdeg[i],
    )


def gps_raw_int(w: WireState, i: int) -> Fields:
    """GPS_RAW_INT: a perfect 3D fix at the true position (noise is the Fleet's business)."""
    return (
        w.t_us,
        mavlink.GPS_FIX_TYPE_3D_FIX,
        w.lat_e7[i],
        w.lon_e7[i],
        w.alt_mm[i],
        _GPS_DOP_X100,
        _GPS_DOP_X100,
        w.ground_speed_cms[i],
        w.course_cdeg[i],
        _GPS_SATELLITES,
    )


def sys_status(w: WireState, i: int) -> Fields:
    """SYS_STATUS: sensors present/enabled/healthy; controllers enabled only while armed.

    A crashed vehicle reports its rate and attitude control, motor outputs and AHRS unhealthy.
    The pre-arm check bit is present and enabled, and healthy when the vehicle could be armed: as
    in ArduPilot, whose pre-arm checks pass while armed and leave the flight mode to the arming
    command itself, that is every vehicle but a crashed one. There is no battery model, so battery
    fields say "unknown".
    """
    present = _SENSORS | _CONTROL | mavlink.MAV_SYS_STATUS_PREARM_CHECK
    enabled = _SENSORS | mavlink.MAV_SYS_STATUS_PREARM_CHECK | (_CONTROL if w.armed[i] else 0)
    # No geofence is present, so none is breached: its health bit is set, as ArduPilot does
    # (tools such as MAVProxy read a clear bit as "fence breach").
    health = (present & ~_BROKEN_BY_CRASH if w.crashed[i] else present) | mavlink.MAV_SYS_STATUS_GEOFENCE
    return (present, enabled, health, 0, _UINT16_UNKNOWN, -1, -1, 0, 0, 0, 0, 0, 0)


def extended_sys_state(w: WireState, i: int) -> Fields:
    """EXTENDED_SYS_STATE: the landed state (MAV_LANDED_STATE)."""
    return (mavlink.MAV_VTOL_STATE_UNDEFINED, w.landed_state[i])


def home_position(w: WireState, i: int) -> Fields:
    """HOME_POSITION: where the vehicle started (RTL's target), in WGS84 and in the local NED frame.

    The orientation is level and north-facing and there is no approach vector, as ArduPilot sends.
    """
    homes = w.homes
    x, y, z = homes.pos_ned_m[i]
    return (homes.lat_e7[i], homes.lon_e7[i], homes.alt_mm[i], x, y, z, _IDENTITY_Q, 0.0, 0.0, 0.0, w.t_us)


def gps_global_origin(w: WireState, _i: int) -> Fields:
    """GPS_GLOBAL_ORIGIN: the EKF origin, the WGS84 point where LOCAL_POSITION_NED is zero."""
    homes = w.homes
    return (homes.origin_lat_e7, homes.origin_lon_e7, homes.origin_alt_mm, w.t_us)


def servo_output_raw(w: WireState, i: int) -> Fields:
    """SERVO_OUTPUT_RAW: the four rotor outputs as PWM ``1000 + 1000·ω/ω_max`` (µs)."""
    s1, s2, s3, s4 = w.servo_pwm[i]
    return (w.t_us & 0xFFFFFFFF, 0, s1, s2, s3, s4, 0, 0, 0, 0)


def wind(w: WireState, i: int) -> Fields:
    """WIND: direction the wind comes from (deg), horizontal speed and vertical speed (down)."""
    return (w.wind_direction_deg[i], w.wind_speed_mps[i], w.wind_speed_z_mps[i])


def autopilot_version(system_id: int) -> mavlink.MAVLink_message:
    """AUTOPILOT_VERSION: what the simulated autopilot supports (no MAVFTP, no mission protocol).

    Its vendor and product ids are the SITL's own (``mavlink_profile.SITL_VENDOR_ID`` and
    ``SITL_PRODUCT_ID``): HEARTBEAT says ArduPilot for both, this is how a GCS tells them apart.
    """
    return mavlink.MAVLink_autopilot_version_message(
        _VEHICLE_CAPABILITIES,
        FLIGHT_SW_VERSION,
        0,
        0,
        0,
        bytes(8),
        bytes(8),
        bytes(8),
        SITL_VENDOR_ID,
        SITL_PRODUCT_ID,
        system_id,
    )


def statustext(severity: int, text: str) -> mavlink.MAVLink_message:
    """STATUSTEXT: an event for the operator (crash, failsafe, landed), cut to 50 characters."""
    return mavlink.MAVLink_statustext_message(severity, text[:50].encode("ascii", "replace"))


TELEMETRY: dict[str, tuple[type, FieldsBuilder]] = {
    "HEARTBEAT": (mavlink.MAVLink_heartbeat_message, heartbeat),
    "ATTITUDE": (mavlink.MAVLink_attitude_message, attitude),
    "ATTITUDE_QUATERNION": (mavlink.MAVLink_attitude_quaternion_message, attitude_quaternion),
    "LOCAL_POSITION_NED": (mavlink.MAVLink_local_position_ned_message, local_position_ned),
    "GLOBAL_POSITION_INT": (mavlink.MAVLink_global_position_int_message, global_position_int),
    "GPS_RAW_INT": (mavlink.MAVLink_gps_raw_int_message, gps_raw_int),
    "SYS_STATUS": (mavlink.MAVLink_sys_status_message, sys_status),
    "EXTENDED_SYS_STATE": (mavlink.MAVLink_extended_sys_state_message, extended_sys_state),
    "HOME_POSITION": (mavlink.MAVLink_home_position_message, home_position),
    "GPS_GLOBAL_ORIGIN": (mavlink.MAVLink_gps_global_origin_message, gps_global_origin),
    "SERVO_OUTPUT_RAW": (mavlink.MAVLink_servo_output_raw_message, servo_output_raw),
    "WIND": (mavlink.MAVLink_wind_message, wind),
}
"""Streamed messages by name: pymavlink class and fields builder; every name in
``DEFAULT_MESSAGE_RATES_HZ`` has one. The others (GPS_GLOBAL_ORIGIN) are sent once at start-up
and on request, and stream only when a GCS sets an interval for them."""

ANNOUNCED_AT_START = ("GPS_GLOBAL_ORIGIN", "HOME_POSITION")
"""What ArduPilot sends once when its EKF origin and home are set: here, with the first telemetry."""


def build(name: str, w: WireState, i: int) -> mavlink.MAVLink_message:
    """Streamed message ``name`` of vehicle ``i`` as a pymavlink message object."""
    message_class, fields = TELEMETRY[name]
    return message_class(*fields(w, i))


MESSAGE_NAMES_BY_ID: dict[int, str] = {
    msg_id: message_class.msgname
    for msg_id, message_class in mavlink.mavlink_map.items()
    if message_class.msgname in TELEMETRY
}
"""Message id → name for the streamed messages (SET_MESSAGE_INTERVAL and REQUEST_MESSAGE use ids)."""
