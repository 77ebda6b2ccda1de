"""How fast the tlogs of a run are read: pymavlink's reader (the old path, kept here as the reference)
and ``gcs.results.telemetry.read_tlog`` side by side, on the same files, with a check that both give
identical telemetry.

Run by hand:

    python benchmarks/tlog_read.py                          # a synthetic 64-vehicle run, 40 s
    python benchmarks/tlog_read.py --vehicles 16 --duration-s 20
    python benchmarks/tlog_read.py --run-dir /tmp/tlog-s1   # and the tlogs of a real run

The synthetic run is what ``python benchmarks/mission_speed.py --grids 64`` logs per vehicle,
framed by the SITL's own framer (``protocols.mavlink_framing.Framer``): ATTITUDE,
ATTITUDE_QUATERNION, LOCAL_POSITION_NED, GLOBAL_POSITION_INT and SERVO_OUTPUT_RAW every 20 ms step,
WIND at 10 Hz, GPS_RAW_INT at 5 Hz, HEARTBEAT, SYS_STATUS and EXTENDED_SYS_STATE at 1 Hz,
parameters and a status text at the start.

For each set it prints the records read, the messages per second of each reader (the fastest of
``--repeats`` wall times over the whole set, one process: the machine is shared) and the ratio.
:func:`read_tlog_pymavlink` is also the reference ``tests/unit/gcs/test_telemetry.py`` compares the
reader with.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gcs.results.logs import TlogWriter, sysid_of_tlog, tlog_path
from gcs.results.telemetry import (
    GLOBAL_POSITION_SCALE,
    PWM_MIN_US,
    PWM_SPAN_US,
    ROTOR_COUNT,
    StatusEvent,
    VehicleTelemetry,
    read_tlog,
    wind_enu_from_wind_message,
)
from protocols.errors import UserError
from protocols.frames import euler_paper_from_ned, ned_to_enu
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_framing import Framer
from protocols.mavlink_profile import CopterMode

STEP_US = 20_000
_UINT32_SPAN = 2**32
_WALL_CLOCK_START_US = 1_765_000_000_000_000  # tlog stamps are wall-clock microseconds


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

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.times, dtype=float)
        rows = np.asarray(self.rows, dtype=float).reshape(len(self.rows), self.width)
        return t, rows


class _Reader:
    """The reference: one vehicle's pymavlink messages in log order, a handler per message type."""

    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        self.stream_s = 0.0
        self._servo_wraps = 0
        self._servo_last_us = -1
        self.position = _Series(6)
        self.attitude = _Series(3)
        self.global_position = _Series(6)
        self.clock_stamps_us: list[int] = []
        self.clock_records_us: list[int] = []
        self.motors = _Series(ROTOR_COUNT)
        self.wind = _Series(3)
        self.status = _Series(2)
        self.landed = _Series(1)
        self.events: list[StatusEvent] = []
        self.params: dict[str, float] = {}
        self.handlers: dict[str, Callable[[mavlink.MAVLink_message], None]] = {
            "LOCAL_POSITION_NED": self.on_local_position_ned,
            "ATTITUDE": self.on_attitude,
            "GLOBAL_POSITION_INT": self.on_global_position_int,
            "SERVO_OUTPUT_RAW": self.on_servo_output_raw,
            "WIND": self.on_wind,
            "HEARTBEAT": self.on_heartbeat,
            "EXTENDED_SYS_STATE": self.on_extended_sys_state,
            "STATUSTEXT": self.on_statustext,
            "PARAM_VALUE": self.on_param_value,
        }

    def _boot_time(self, msg: mavlink.MAVLink_message) -> float:
        """The message's ``time_boot_ms`` in seconds; the stream time and the clock pair follow it."""
        self.stream_s = max(self.stream_s, msg.time_boot_ms / 1000.0)
        self.clock_stamps_us.append(msg.time_boot_ms * 1000)
        self.clock_records_us.append(round(msg._timestamp * 1e6))  # the stamp's unsigned 64 bits
        return msg.time_boot_ms / 1000.0

    def on_local_position_ned(self, msg: mavlink.MAVLink_message) -> None:
        self.position.add(self._boot_time(msg), (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))

    def on_attitude(self, msg: mavlink.MAVLink_message) -> None:
        self.attitude.add(self._boot_time(msg), (msg.roll, msg.pitch, msg.yaw))

    def on_global_position_int(self, msg: mavlink.MAVLink_message) -> None:
        self.global_position.add(self._boot_time(msg), (msg.lat, msg.lon, msg.alt, msg.vx, msg.vy, msg.vz))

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
        global_t, wgs84 = self.global_position.arrays()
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
            global_t_s=global_t,
            geodetic=wgs84[:, :3] / GLOBAL_POSITION_SCALE,
            global_vel_enu_mps=ned_to_enu(wgs84[:, 3:] / 100.0),
            clock_stamp_us=np.asarray(self.clock_stamps_us, dtype=np.int64),
            clock_record_us=np.asarray(self.clock_records_us, dtype=np.uint64).view(np.int64),
            events=tuple(self.events),
            params=dict(self.params),
        )


def read_tlog_pymavlink(path: str | Path, sysid: int | None = None) -> VehicleTelemetry:
    """The old ``gcs.results.telemetry.read_tlog``: every message through pymavlink's tlog reader.

    The reference the new reader must equal bit for bit (same arguments, results and UserErrors).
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


_CLOCK_PAIRS = ("clock_stamp_us", "clock_record_us")


def differences(a: VehicleTelemetry, b: VehicleTelemetry) -> list[str]:
    """The fields in which two telemetries are not identical (arrays: dtype, shape and every bit).

    The clock pairs are compared unless one side has none: ``read_tlog`` gives a damaged log none
    (the record stamps pymavlink gives the frames it assembled are not in what it reads; see
    :mod:`gcs.results.telemetry`).
    """
    different = []
    pairs_known = a.clock_stamp_us.size > 0 and b.clock_stamp_us.size > 0
    for item in dataclasses.fields(VehicleTelemetry):
        x, y = getattr(a, item.name), getattr(b, item.name)
        if item.name in _CLOCK_PAIRS and not pairs_known:
            continue
        if isinstance(x, np.ndarray):
            same = x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
        elif isinstance(x, dict):
            same = list(x.items()) == list(y.items())
        else:
            same = x == y
        if not same:
            different.append(item.name)
    return different


_LAT_E7, _LON_E7 = 473977420, 85455940


def _step_messages(t_us: int, step: int, column: int, row: int) -> list[tuple[type, tuple]]:
    """The (message class, constructor fields) a vehicle of the grid sends at one 20 ms step."""
    t_s, ms = t_us / 1e6, t_us // 1000
    up_m, north_m, east_m = min(t_s, 3.0), -2.0 * row + max(t_s - 3.0, 0.0), -2.0 * column
    yaw = 0.01 * math.sin(t_s)
    messages: list[tuple[type, tuple]] = [
        (mavlink.MAVLink_attitude_message, (ms, 0.001, -0.02, yaw, 0.0, 0.0, 0.0)),
        (mavlink.MAVLink_attitude_quaternion_message, (ms, 1.0, 0.0, -0.01, yaw / 2, 0.0, 0.0, 0.0)),
        (mavlink.MAVLink_local_position_ned_message, (ms, north_m, east_m, -up_m, 1.0, 0.0, -0.1)),
        (mavlink.MAVLink_global_position_int_message, (ms, _LAT_E7, _LON_E7, 3000, 3000, 100, 0, 0, 0)),
        (mavlink.MAVLink_servo_output_raw_message, (t_us, 0, 1480, 1490, 1485, 1495, 0, 0, 0, 0)),
    ]
    if step % 5 == 0:
        messages.append((mavlink.MAVLink_wind_message, (270.0, 0.5, 0.0)))
    if step % 10 == 0:
        gps = (t_us, 3, _LAT_E7, _LON_E7, 3000, 100, 100, 0, 0, 10)
        messages.append((mavlink.MAVLink_gps_raw_int_message, gps))
    if step % 50 == 0:
        messages += [
            (mavlink.MAVLink_heartbeat_message, (2, 3, 129, CopterMode.GUIDED, 4, 3)),
            (mavlink.MAVLink_sys_status_message, (0, 0, 0, 500, 12600, -1, -1, 0, 0, 0, 0, 0, 0)),
            (mavlink.MAVLink_extended_sys_state_message, (0, 2)),
        ]
    return messages


def write_synthetic_vehicle_log(path: Path, sysid: int, duration_s: float) -> int:
    """One vehicle's tlog as a grid mission logs it (climb to 3 m, 1 m/s north); returns its records."""
    framer = Framer(sysid, 1)
    column, row = divmod(sysid - 1, 8)
    start = [
        (mavlink.MAVLink_param_value_message, (b"VEH_MASS_KG", 0.26, 9, 2, 0)),
        (mavlink.MAVLink_param_value_message, (b"VEH_THR_MAX_N", 7.5, 9, 2, 1)),
        (mavlink.MAVLink_statustext_message, (6, b"SITL vehicle ready", 0, 0)),
    ]
    with TlogWriter(path, clock_us=lambda: 0) as log:
        for step in range(round(duration_s * 1e6 / STEP_US) + 1):
            t_us = step * STEP_US
            messages = _step_messages(t_us, step, column, row)
            for message_class, fields in start + messages if step == 0 else messages:
                log.write_frame(_WALL_CLOCK_START_US + t_us, framer.frame_fields(message_class, fields))
        return log.count


def best_time_s(read: Callable[[Path], VehicleTelemetry], paths: list[Path], repeats: int) -> float:
    """The shortest of ``repeats`` wall times to read every file (the machine is shared and noisy)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for path in paths:
            read(path)
        times.append(time.perf_counter() - start)
    return min(times)


def compare(name: str, paths: list[Path], records: int, repeats: int) -> None:
    """Check that both readers agree on every file, then print the throughput of each."""
    mismatched = {
        path.name: different
        for path in paths
        if (different := differences(read_tlog_pymavlink(path), read_tlog(path)))
    }
    old_s = best_time_s(read_tlog_pymavlink, paths, repeats)
    new_s = best_time_s(read_tlog, paths, repeats)
    print(
        f"{name}: {len(paths)} logs, {records} records; "
        f"pymavlink {old_s:.2f} s ({records / old_s:,.0f} msg/s), "
        f"read_tlog {new_s:.3f} s ({records / new_s:,.0f} msg/s): {old_s / new_s:.1f}x; "
        + (f"DIFFERENT: {mismatched}" if mismatched else "identical results")
    )


def count_records(path: Path) -> int:
    """Records in a tlog, counted by pymavlink (every message it returns, BAD_DATA included)."""
    connection = mavutil.mavlink_connection(str(path))
    try:
        count = 0
        while connection.recv_msg() is not None:
            count += 1
        return count
    finally:
        connection.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=64, help="vehicles of the synthetic run")
    parser.add_argument("--duration-s", type=float, default=40.0, help="telemetry per synthetic vehicle")
    parser.add_argument("--run-dir", type=Path, action="append", default=[], help="a run directory to read")
    parser.add_argument("--repeats", type=int, default=3, help="reads of each set; the fastest counts")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        paths = [tlog_path(scratch, sysid) for sysid in range(1, args.vehicles + 1)]
        records = sum(
            write_synthetic_vehicle_log(p, sysid, args.duration_s) for sysid, p in enumerate(paths, 1)
        )
        compare(f"synthetic {args.vehicles}-vehicle run, {args.duration_s:g} s", paths, records, args.repeats)
    for run_dir in args.run_dir:
        paths = sorted(run_dir.glob("vehicle-*.tlog"))
        compare(str(run_dir), paths, sum(count_records(p) for p in paths), args.repeats)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
