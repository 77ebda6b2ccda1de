"""Reads a vehicle's tlog back into arrays: the logged telemetry that metrics and figures are made of.

Time is the vehicle's own clock, never the tlog record stamps: ``time_boot_ms`` of
LOCAL_POSITION_NED and ATTITUDE, ``time_usec`` of SERVO_OUTPUT_RAW (32-bit, unwrapped). Messages
without a time field (HEARTBEAT, WIND, EXTENDED_SYS_STATE, STATUSTEXT, PARAM_VALUE) take the
latest vehicle time seen before them in the log ("stream time"), which in lockstep is the step
they were emitted at. Samples whose time does not advance (a repeated step) are dropped, keeping
the first, so every time axis is strictly increasing.

Frames and units (see protocols.frames): positions and velocities ENU in metres and m/s;
attitude as the paper's ``[φ, θ, ψ]`` (ENU/FLU, ψ = 0 faces east) in radians; wind ENU m/s, the
velocity of the air (where it blows to).

The WIND message (ardupilotmega) follows ArduPilot: ``direction`` is where the wind comes FROM in
degrees clockwise from north, ``speed`` the horizontal speed, ``speed_z`` the vertical component
in NED (positive down), all m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.logs import sysid_of_tlog
from protocols.errors import UserError
from protocols.frames import euler_paper_from_ned, ned_to_enu
from protocols.mavlink_dialect import mavlink, mavutil

FloatArray = NDArray[np.float64]

PWM_MIN_US = 1000.0  # SERVO_OUTPUT_RAW of a stopped rotor
PWM_SPAN_US = 1000.0  # PWM_MIN_US + PWM_SPAN_US is a rotor at ω_max
ROTOR_COUNT = 4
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
        events: STATUSTEXT messages in log order.
        params: the last PARAM_VALUE of each parameter name the vehicle sent.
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


class _Series:
    """Rows of one message type with their times, dropping rows whose time does not advance."""

    def __init__(self, width: int) -> None:
        self.times: list[float] = []
        self.rows: list[tuple[float, ...]] = []
        self.width = width

    def add(self, t_s: float, row: tuple[float, ...]) -> None:
        if self.times and t_s <= self.times[-1]:
            return
        self.times.append(t_s)
        self.rows.append(row)

    def arrays(self) -> tuple[FloatArray, FloatArray]:
        t = np.asarray(self.times, dtype=float)
        rows = np.asarray(self.rows, dtype=float).reshape(len(self.rows), self.width)
        return t, rows


class _Reader:
    """Accumulates one vehicle's messages in log order (a dispatch table keyed by message type).

    Handlers keep the wire values; :meth:`result` converts frames and units once, on whole arrays.
    """

    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        self.stream_s = 0.0
        self._servo_wraps = 0
        self._servo_last_us = -1
        self.position = _Series(6)
        self.attitude = _Series(3)
        self.motors = _Series(ROTOR_COUNT)
        self.wind = _Series(3)
        self.status = _Series(2)
        self.landed = _Series(1)
        self.events: list[StatusEvent] = []
        self.params: dict[str, float] = {}
        self.handlers = {
            "LOCAL_POSITION_NED": self.on_local_position_ned,
            "ATTITUDE": self.on_attitude,
            "SERVO_OUTPUT_RAW": self.on_servo_output_raw,
            "WIND": self.on_wind,
            "HEARTBEAT": self.on_heartbeat,
            "EXTENDED_SYS_STATE": self.on_extended_sys_state,
            "STATUSTEXT": self.on_statustext,
            "PARAM_VALUE": self.on_param_value,
        }

    def _boot_time(self, time_boot_ms: int) -> float:
        self.stream_s = max(self.stream_s, time_boot_ms / 1000.0)
        return time_boot_ms / 1000.0

    def on_local_position_ned(self, msg: mavlink.MAVLink_message) -> None:
        self.position.add(self._boot_time(msg.time_boot_ms), (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))

    def on_attitude(self, msg: mavlink.MAVLink_message) -> None:
        self.attitude.add(self._boot_time(msg.time_boot_ms), (msg.roll, msg.pitch, msg.yaw))

    def on_servo_output_raw(self, msg: mavlink.MAVLink_message) -> None:
        if msg.time_usec < self._servo_last_us:
            self._servo_wraps += 1
        self._servo_last_us = msg.time_usec
        t_s = (msg.time_usec + self._servo_wraps * _UINT32_SPAN) / 1e6
        self.stream_s = max(self.stream_s, t_s)
        self.motors.add(t_s, (msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw))

    def on_wind(self, msg: mavlink.MAVLink_message) -> None:
        self.wind.add(self.stream_s, (msg.direction, msg.speed, msg.speed_z))

    def on_heartbeat(self, msg: mavlink.MAVLink_message) -> None:
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        self.status.add(self.stream_s, (float(armed), float(msg.custom_mode)))

    def on_extended_sys_state(self, msg: mavlink.MAVLink_message) -> None:
        self.landed.add(self.stream_s, (float(msg.landed_state),))

    def on_statustext(self, msg: mavlink.MAVLink_message) -> None:
        self.events.append(StatusEvent(self.stream_s, int(msg.severity), str(msg.text).rstrip("\x00")))

    def on_param_value(self, msg: mavlink.MAVLink_message) -> None:
        self.params[str(msg.param_id).rstrip("\x00")] = float(msg.param_value)

    def result(self) -> VehicleTelemetry:
        t, pos_vel_ned = self.position.arrays()
        att_t, euler_ned = self.attitude.arrays()
        motor_t, pwm = self.motors.arrays()
        wind_t, wind = self.wind.arrays()
        status_t, status = self.status.arrays()
        landed_t, landed = self.landed.arrays()
        return VehicleTelemetry(
            sysid=self.sysid,
            t_s=t,
            pos_enu_m=ned_to_enu(pos_vel_ned[:, :3]),
            vel_enu_mps=ned_to_enu(pos_vel_ned[:, 3:]),
            att_t_s=att_t,
            euler_rad=euler_paper_from_ned(euler_ned),
            motor_t_s=motor_t,
            motor_fraction=np.clip((pwm - PWM_MIN_US) / PWM_SPAN_US, 0.0, 1.0),
            wind_t_s=wind_t,
            wind_enu_mps=wind_enu_from_wind_message(wind[:, 0], wind[:, 1], wind[:, 2]),
            status_t_s=status_t,
            armed=status[:, 0].astype(bool),
            mode=status[:, 1].astype(np.int64),
            landed_t_s=landed_t,
            landed_state=landed[:, 0].astype(np.int64),
            events=tuple(self.events),
            params=dict(self.params),
        )


def read_tlog(path: str | Path, sysid: int | None = None) -> VehicleTelemetry:
    """Read one vehicle's telemetry from a tlog with pymavlink.

    Args:
        path: the tlog file.
        sysid: the vehicle whose messages to keep (others in the file are ignored); by default the
            id in the file name (``vehicle-<sysid>.tlog``), else the sender of the first HEARTBEAT.

    Raises:
        UserError: the file is missing, or no vehicle can be told from it.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: telemetry log not found.")
    wanted = sysid if sysid is not None else sysid_of_tlog(path)
    connection = mavutil.mavlink_connection(str(path))
    reader: _Reader | None = _Reader(wanted) if wanted is not None else None
    try:
        while (msg := connection.recv_msg()) is not None:
            kind = msg.get_type()
            if reader is None:
                if kind != "HEARTBEAT":
                    continue
                reader = _Reader(msg.get_srcSystem())
            handler = reader.handlers.get(kind)
            if handler is not None and msg.get_srcSystem() == reader.sysid:
                handler(msg)
    finally:
        connection.close()
    if reader is None:
        raise UserError(f"{path}: no HEARTBEAT in the log, so it names no vehicle; pass its system id.")
    return reader.result()
