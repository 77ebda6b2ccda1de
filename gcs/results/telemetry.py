"""Reads a vehicle's tlog back into arrays: the logged telemetry that metrics and figures are made of.

Time is the vehicle's own clock: ``time_boot_ms`` of LOCAL_POSITION_NED, ATTITUDE and
GLOBAL_POSITION_INT, ``time_usec`` of SERVO_OUTPUT_RAW (32-bit, unwrapped). Messages without a
time field (HEARTBEAT, WIND, EXTENDED_SYS_STATE, STATUSTEXT, PARAM_VALUE) take the latest vehicle
time seen before them in the log ("stream time"), which in lockstep is the step they were emitted
at. Samples whose time does not advance (a repeated step) are dropped, keeping the first, so every
time axis is strictly increasing. The tlog record stamps (when the GCS logged each record, on its
clock) come beside the vehicle's stamps of the same samples, so that the vehicle's clock can be
placed on the GCS's (:mod:`gcs.results.placement`); nothing else here uses them.

Frames and units (see protocols.frames): LOCAL_POSITION_NED positions and velocities ENU in metres
and m/s, relative to the vehicle's own local origin (the mission frame only for the built-in
SITL); GLOBAL_POSITION_INT as WGS84 latitude and longitude in degrees and altitude in metres (its
datum, AMSL), velocity ENU m/s; attitude as the paper's ``[φ, θ, ψ]`` (ENU/FLU, ψ = 0 faces east)
in radians; wind ENU m/s, the velocity of the air (where it blows to).

Reading: the file is split into records and judged in memory as pymavlink's tlog reader would
(:mod:`protocols.mavlink_frames`: the same messages, damaged records included), and only the
handled message types are unpacked, each type at once with numpy; about 20 times faster than
decoding every message with pymavlink (``benchmarks/tlog_read.py``). A record's stamp is read
where its frame lies whole after it in the file: in every log our GCS writes. pymavlink's reading
of a damaged log assembles frames elsewhere (:mod:`protocols.mavlink_frames` hands over copies,
without the stamp pymavlink gave them), so a damaged log comes without record stamps.

The WIND message (ardupilotmega) follows ArduPilot: ``direction`` is where the wind comes FROM in
degrees clockwise from north, ``speed`` the horizontal speed, ``speed_z`` the vertical component
in NED (positive down), all m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.results.logs import sysid_of_tlog
from protocols.errors import UserError
from protocols.frames import euler_paper_from_ned, ned_to_enu
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_frames import TLOG_STAMP_BYTES, TlogFrames, read_tlog_frames

FloatArray = NDArray[np.float64]

PWM_MIN_US = 1000.0  # SERVO_OUTPUT_RAW of a stopped rotor
PWM_SPAN_US = 1000.0  # PWM_MIN_US + PWM_SPAN_US is a rotor at ω_max
ROTOR_COUNT = 4
GLOBAL_POSITION_SCALE = np.array([1e7, 1e7, 1e3])  # GLOBAL_POSITION_INT's lat, lon (1e-7 deg), alt (mm)
_NO_STAMPS = np.zeros(0, dtype=np.int64)
_UINT32_SPAN = 2**32


@dataclass(frozen=True)
class StatusEvent:
    """One STATUSTEXT from the vehicle: stream time in seconds, MAV_SEVERITY number, text."""

    t_s: float
    severity: int
    text: str


@dataclass(frozen=True)
class VehicleTelemetry:
    """Everything the metrics and figures use of one vehicle's log; each series has its own time axis.

    Attributes:
        sysid: the vehicle's MAVLink system id.
        t_s: LOCAL_POSITION_NED times, seconds since boot, shape (K,).
        pos_enu_m: positions, (K, 3).
        vel_enu_mps: velocities, (K, 3).
        att_t_s: ATTITUDE times, (A,).
        euler_rad: paper attitude ``[φ, θ, ψ]``, (A, 3).
        motor_t_s: SERVO_OUTPUT_RAW times, (M,).
        motor_fraction: rotor speed as a fraction of ω_max, from PWM 1000 + 1000·ω/ω_max, (M, 4).
        wind_t_s: WIND stream times, (W,).
        wind_enu_mps: air velocity, (W, 3).
        status_t_s: HEARTBEAT stream times, (H,).
        armed: SAFETY_ARMED bit of each heartbeat, (H,).
        mode: custom_mode of each heartbeat (protocols.mavlink_profile.CopterMode numbers), (H,).
        landed_t_s: EXTENDED_SYS_STATE stream times, (L,).
        landed_state: MAV_LANDED_STATE numbers, (L,).
        global_t_s: GLOBAL_POSITION_INT times, (G,).
        geodetic: ``[lat_deg, lon_deg, alt_m]`` of each, (G, 3).
        global_vel_enu_mps: its velocity, (G, 3).
        clock_stamp_us: the vehicle's stamp (``time_boot_ms · 1000``) of every LOCAL_POSITION_NED,
            ATTITUDE and GLOBAL_POSITION_INT in log order, repeated steps included, (P,); empty
            for a damaged log (module docstring).
        clock_record_us: the tlog record stamp of each, microseconds, (P,) (its 64 unsigned bits as
            int64: a stamp past 2**63 µs, junk, reads negative).
        events: STATUSTEXT messages in log order.
        params: the last PARAM_VALUE of each parameter name the vehicle sent.

    As read, times are the vehicle's clock and positions its LOCAL_POSITION_NED;
    :func:`gcs.results.placement.placed` gives the same telemetry on the run's clock and in the
    mission frame.
    """

    sysid: int
    t_s: FloatArray
    pos_enu_m: FloatArray
    vel_enu_mps: FloatArray
    att_t_s: FloatArray
    euler_rad: FloatArray
    motor_t_s: FloatArray
    motor_fraction: FloatArray
    wind_t_s: FloatArray
    wind_enu_mps: FloatArray
    status_t_s: FloatArray
    armed: NDArray[np.bool_]
    mode: NDArray[np.int64]
    landed_t_s: FloatArray
    landed_state: NDArray[np.int64]
    global_t_s: FloatArray
    geodetic: FloatArray
    global_vel_enu_mps: FloatArray
    clock_stamp_us: NDArray[np.int64]
    clock_record_us: NDArray[np.int64]
    events: tuple[StatusEvent, ...] = ()
    params: dict[str, float] = field(default_factory=dict)


def wind_enu_from_wind_message(
    direction_deg: ArrayLike, speed_mps: ArrayLike, speed_z_mps: ArrayLike
) -> FloatArray:
    """ENU air velocity from the WIND message's from-direction, horizontal speed and NED vertical speed.

    Accepts scalars or arrays (one message per element); the vector is on the last axis.
    """
    origin = np.deg2rad(np.asarray(direction_deg, dtype=float))
    speed = np.asarray(speed_mps, dtype=float)
    north, east = -speed * np.cos(origin), -speed * np.sin(origin)
    return ned_to_enu(
        np.stack(np.broadcast_arrays(north, east, np.asarray(speed_z_mps, dtype=float)), axis=-1)
    )


_HANDLED = (  # the message types the metrics and figures use
    mavlink.MAVLink_local_position_ned_message,
    mavlink.MAVLink_attitude_message,
    mavlink.MAVLink_global_position_int_message,
    mavlink.MAVLink_servo_output_raw_message,
    mavlink.MAVLink_wind_message,
    mavlink.MAVLink_heartbeat_message,
    mavlink.MAVLink_extended_sys_state_message,
    mavlink.MAVLink_statustext_message,
    mavlink.MAVLink_param_value_message,
)


def read_tlog(path: str | Path, sysid: int | None = None) -> VehicleTelemetry:
    """Read one vehicle's telemetry from a tlog.

    The messages are those pymavlink's tlog reader (``mavutil.mavlink_connection(path)``) returns,
    damaged records handled as it handles them (:func:`protocols.mavlink_frames.read_tlog_frames`),
    but only the handled types are decoded, all messages of a type at once.

    Args:
        path: the file.
        sysid: the vehicle whose messages to keep (others in the file are ignored); by default the
            id in the file name (``vehicle-<sysid>.tlog``), else the sender of the first HEARTBEAT
            (messages logged before that heartbeat are ignored).

    Raises:
        UserError: the file is missing, or no vehicle can be told from it.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: telemetry log not found.")
    data = path.read_bytes()
    frames = read_tlog_frames(data, [message_class.id for message_class in _HANDLED])
    wanted = sysid if sysid is not None else sysid_of_tlog(path)
    first = 0
    if wanted is None:
        heartbeats = np.flatnonzero(frames.msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT)
        if heartbeats.size == 0:
            raise UserError(f"{path}: no HEARTBEAT in the log, so it names no vehicle; pass its system id.")
        first = int(heartbeats[0])
        wanted = int(frames.src_system[first])
    rows = np.flatnonzero(frames.src_system == wanted)
    return _telemetry(wanted, frames, rows[rows >= first], len(data))


def _record_stamps_us(
    frames: TlogFrames, rows: NDArray[np.int64], file_bytes: int
) -> NDArray[np.int64] | None:
    """The tlog record stamps of frames ``rows``; None when a frame is not whole in the file after its
    stamp (a copy pymavlink assembled, in a damaged log: module docstring)."""
    start = frames.start[rows]
    if np.any(start >= file_bytes):
        return None
    stamp_bytes = np.frombuffer(frames.data, np.uint8)[start[:, None] + np.arange(-TLOG_STAMP_BYTES, 0)]
    return stamp_bytes.copy().view(">u8").reshape(len(rows)).astype(np.uint64).view(np.int64)


def _telemetry(sysid: int, frames: TlogFrames, rows: NDArray[np.int64], file_bytes: int) -> VehicleTelemetry:
    """The vehicle's telemetry from its handled frames ``rows`` of ``frames``, in log order.

    Each message type is unpacked at once, into wire values; frames and units are converted once, on
    whole arrays.
    """
    msg_id = frames.msg_id[rows]

    def fields(message_class: type) -> tuple[NDArray[np.bool_], np.ndarray]:
        mine = msg_id == message_class.id
        return mine, frames.fields(rows[mine], message_class)

    is_position, position = fields(mavlink.MAVLink_local_position_ned_message)
    is_attitude, attitude = fields(mavlink.MAVLink_attitude_message)
    is_global, global_position = fields(mavlink.MAVLink_global_position_int_message)
    is_servo, servo = fields(mavlink.MAVLink_servo_output_raw_message)
    # The vehicle's clock at every frame; "stream time" of untimed messages is the latest before.
    boot_ms = np.full(len(rows), -1, dtype=np.int64)
    boot_ms[is_position] = position["time_boot_ms"]
    boot_ms[is_attitude] = attitude["time_boot_ms"]
    boot_ms[is_global] = global_position["time_boot_ms"]
    is_boot_timed = boot_ms >= 0
    clock_s = np.where(is_boot_timed, boot_ms / 1000.0, -np.inf)
    clock_s[is_servo] = _unwrapped_us(servo["time_usec"]) / 1e6
    stream_s = np.maximum.accumulate(np.maximum(clock_s, 0.0))
    record_us = _record_stamps_us(frames, rows[is_boot_timed], file_bytes)

    is_wind, wind = fields(mavlink.MAVLink_wind_message)
    is_heartbeat, heartbeat = fields(mavlink.MAVLink_heartbeat_message)
    is_landed, landed = fields(mavlink.MAVLink_extended_sys_state_message)
    is_status, status = fields(mavlink.MAVLink_statustext_message)
    _, param = fields(mavlink.MAVLink_param_value_message)

    t, pos_vel_ned = _advancing(clock_s[is_position], position, ("x", "y", "z", "vx", "vy", "vz"))
    att_t, euler_ned = _advancing(clock_s[is_attitude], attitude, ("roll", "pitch", "yaw"))
    global_t, wgs84 = _advancing(clock_s[is_global], global_position, ("lat", "lon", "alt", "vx", "vy", "vz"))
    servos = tuple(f"servo{k + 1}_raw" for k in range(ROTOR_COUNT))
    motor_t, pwm = _advancing(clock_s[is_servo], servo, servos)
    wind_t, wind_rows = _advancing(stream_s[is_wind], wind, ("direction", "speed", "speed_z"))
    status_t, keep = _advancing_mask(stream_s[is_heartbeat])
    landed_t, landed_keep = _advancing_mask(stream_s[is_landed])
    events = tuple(
        StatusEvent(float(t_s), int(severity), _text(text))
        for t_s, severity, text in zip(
            stream_s[is_status].tolist(), status["severity"].tolist(), status["text"].tolist(), strict=True
        )
    )
    params = {
        _text(name): float(value)
        for name, value in zip(param["param_id"].tolist(), param["param_value"].tolist(), strict=True)
    }
    return VehicleTelemetry(
        sysid=sysid,
        t_s=t,
        pos_enu_m=ned_to_enu(pos_vel_ned[:, :3]),
        vel_enu_mps=ned_to_enu(pos_vel_ned[:, 3:]),
        att_t_s=att_t,
        euler_rad=euler_paper_from_ned(euler_ned),
        motor_t_s=motor_t,
        motor_fraction=np.clip((pwm - PWM_MIN_US) / PWM_SPAN_US, 0.0, 1.0),
        wind_t_s=wind_t,
        wind_enu_mps=wind_enu_from_wind_message(wind_rows[:, 0], wind_rows[:, 1], wind_rows[:, 2]),
        status_t_s=status_t,
        armed=(heartbeat["base_mode"][keep] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) != 0,
        mode=heartbeat["custom_mode"][keep].astype(np.int64),
        landed_t_s=landed_t,
        landed_state=landed["landed_state"][landed_keep].astype(np.int64),
        global_t_s=global_t,
        geodetic=wgs84[:, :3] / GLOBAL_POSITION_SCALE,
        global_vel_enu_mps=ned_to_enu(wgs84[:, 3:] / 100.0),
        clock_stamp_us=boot_ms[is_boot_timed] * 1000 if record_us is not None else _NO_STAMPS,
        clock_record_us=record_us if record_us is not None else _NO_STAMPS,
        events=events,
        params=params,
    )


def _unwrapped_us(time_usec: NDArray[np.uint32]) -> NDArray[np.int64]:
    """A 32-bit microsecond clock unwrapped: every step backwards is one more wrap past 2**32."""
    wraps = np.concatenate(([0], np.cumsum(time_usec[1:] < time_usec[:-1])))
    return time_usec.astype(np.int64) + wraps * _UINT32_SPAN


def _advancing_mask(t_s: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The times that advance past every earlier one (a repeated step keeps its first sample), and which."""
    earlier = np.maximum.accumulate(np.concatenate(([-np.inf], t_s)))[:-1]
    keep = t_s > earlier
    return t_s[keep], keep


def _advancing(t_s: FloatArray, fields: np.ndarray, names: tuple[str, ...]) -> tuple[FloatArray, FloatArray]:
    """:func:`_advancing_mask`, and the named fields of the kept samples as float columns, (K, N)."""
    t, keep = _advancing_mask(t_s)
    columns = [fields[name][keep].astype(float) for name in names]
    return t, np.stack(columns, axis=1)


def _text(raw: bytes) -> str:
    """A MAVLink char array as pymavlink gives it: up to the first NUL, ASCII, other bytes replaced."""
    return raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
