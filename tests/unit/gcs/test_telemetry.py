"""Reading tlogs into arrays: vehicle time, frame conversions, motor and wind decoding."""

from __future__ import annotations

import math
import random
import struct
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from benchmarks.tlog_read import differences, read_tlog_pymavlink
from gcs.results.logs import TlogWriter
from gcs.results.telemetry import VehicleTelemetry, read_tlog, wind_enu_from_wind_message
from protocols import mavlink_frames
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink, mavutil
from tests.unit.gcs import results_synthetic as synthetic


def _writer(tmp_path: Path, name: str = "vehicle-2.tlog") -> tuple[TlogWriter, mavlink.MAVLink]:
    return TlogWriter(tmp_path / name, clock_us=lambda: 0), mavlink.MAVLink(None, srcSystem=2, srcComponent=1)


def test_synthetic_log_reads_back_positions_attitude_motors_and_parameters(tmp_path: Path) -> None:
    path = tmp_path / "vehicle-3.tlog"
    synthetic.write_vehicle_log(path, 3, lambda t: synthetic.diamond(3, t), duration_s=2.0)
    v = read_tlog(path)
    assert v.sysid == 3
    np.testing.assert_allclose(v.t_s, np.arange(101) / 50.0)
    expected = np.array([synthetic.diamond(3, t) for t in v.t_s])
    np.testing.assert_allclose(v.pos_enu_m, expected, atol=1e-5)
    np.testing.assert_allclose(v.vel_enu_mps[:, 1], synthetic.SPEED_MPS, atol=1e-4)
    np.testing.assert_allclose(v.euler_rad[:, 2], math.pi / 2, atol=1e-6)  # paper yaw: facing north
    np.testing.assert_allclose(v.motor_fraction, synthetic.MOTOR_FRACTION)
    assert v.armed.tolist() == [True]
    assert v.mode.tolist() == [4]
    assert v.params["VEH_THR_MAX_N"] == pytest.approx(synthetic.MAX_THRUST_N)


def test_ned_messages_become_enu_arrays(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    with writer:
        # North 1, east 2, down -3 (3 m up); moving north.
        writer.write_frame(
            0, mavlink.MAVLink_local_position_ned_message(40, 1.0, 2.0, -3.0, 0.5, 0.0, 0.0).pack(mav)
        )
        # NED yaw 0 faces north: the paper's ψ = π/2; NED pitch up is paper θ negative.
        writer.write_frame(0, mavlink.MAVLink_attitude_message(40, 0.1, 0.2, 0.0, 0, 0, 0).pack(mav))
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    np.testing.assert_allclose(v.pos_enu_m, [[2.0, 1.0, 3.0]])
    np.testing.assert_allclose(v.vel_enu_mps, [[0.0, 0.5, 0.0]])
    np.testing.assert_allclose(v.euler_rad, [[0.1, -0.2, math.pi / 2]], atol=1e-6)
    assert v.t_s.tolist() == [0.04]


def test_global_position_reads_as_degrees_metres_and_enu_velocity(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    with writer:
        # 43.5453° N, 1.3675° E, 160.5 m AMSL; moving 1 m/s north, 2 m/s east, 0.5 m/s down.
        fields = (40, 435453000, 13675000, 160500, 500, 100, 200, 50, 9000)
        writer.write_frame(0, mavlink.MAVLink_global_position_int_message(*fields).pack(mav))
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    assert v.global_t_s.tolist() == [0.04]
    np.testing.assert_allclose(v.geodetic, [[43.5453, 1.3675, 160.5]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(v.global_vel_enu_mps, [[2.0, 1.0, -0.5]])
    assert v.t_s.size == 0  # not LOCAL_POSITION_NED


def test_record_stamps_come_beside_the_vehicle_stamps_of_timed_samples(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    with writer:
        for k, ms in enumerate((20, 40, 40)):  # a repeated step is still a clock sample
            stamp_us = _WALL_CLOCK_US + 1000 * k
            writer.write_frame(stamp_us, mavlink.MAVLink_attitude_message(ms, 0, 0, 0, 0, 0, 0).pack(mav))
            writer.write_frame(stamp_us + 4, mavlink.MAVLink_wind_message(0.0, 1.0, 0.0).pack(mav))
        writer.write_frame(
            _WALL_CLOCK_US + 8000, mavlink.MAVLink_local_position_ned_message(60, 0, 0, 0, 0, 0, 0).pack(mav)
        )
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    assert v.clock_stamp_us.tolist() == [20_000, 40_000, 40_000, 60_000]
    assert (v.clock_record_us - _WALL_CLOCK_US).tolist() == [0, 1000, 2000, 8000]
    assert v.att_t_s.tolist() == [0.02, 0.04]


def test_a_damaged_log_has_no_record_stamps(tmp_path: Path) -> None:
    """pymavlink assembles its frames from the bytes; which stamp it gave them is not kept."""
    data = b"".join(_records(wall_clock=True))
    (tmp_path / "vehicle-2.tlog").write_bytes(data[:200] + b"\x00\x17" + data[200:])
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    assert v.t_s.size > 10
    assert v.clock_stamp_us.size == v.clock_record_us.size == 0


@pytest.mark.parametrize(
    ("direction_deg", "speed", "speed_z", "expected_enu"),
    [
        (0.0, 2.0, 0.0, (0.0, -2.0, 0.0)),  # from the north: blows south
        (90.0, 1.0, 0.0, (-1.0, 0.0, 0.0)),  # from the east: blows west
        (225.0, math.sqrt(2), 0.5, (1.0, 1.0, -0.5)),  # from the south-west, and down
    ],
)
def test_wind_message_is_a_from_direction(direction_deg, speed, speed_z, expected_enu) -> None:
    np.testing.assert_allclose(
        wind_enu_from_wind_message(direction_deg, speed, speed_z), expected_enu, atol=1e-12
    )


def test_untimed_messages_take_the_latest_vehicle_time_and_repeated_steps_are_dropped(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    with writer:
        for ms in (20, 40, 40, 60):
            writer.write_frame(0, mavlink.MAVLink_local_position_ned_message(ms, ms, 0, 0, 0, 0, 0).pack(mav))
            writer.write_frame(0, mavlink.MAVLink_wind_message(0.0, 1.0, 0.0).pack(mav))
        writer.write_frame(0, mavlink.MAVLink_statustext_message(2, b"crash: hit the ground", 0, 0).pack(mav))
        writer.write_frame(0, mavlink.MAVLink_extended_sys_state_message(0, 1).pack(mav))
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    assert v.t_s.tolist() == [0.02, 0.04, 0.06]
    assert v.pos_enu_m[:, 1].tolist() == [20.0, 40.0, 60.0]  # first of the repeated step kept
    assert v.wind_t_s.tolist() == [0.02, 0.04, 0.06]
    assert [(e.t_s, e.severity, e.text) for e in v.events] == [(0.06, 2, "crash: hit the ground")]
    assert v.landed_t_s.tolist() == [0.06]
    assert v.landed_state.tolist() == [1]


def test_servo_time_unwraps_past_32_bits(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    with writer:
        for t_us in (2**32 - 20_000, 2**32 - 1, 5):
            writer.write_frame(
                0,
                mavlink.MAVLink_servo_output_raw_message(
                    t_us % 2**32, 0, 2000, 1000, 1250, 900, 0, 0, 0, 0
                ).pack(mav),
            )
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    assert np.all(np.diff(v.motor_t_s) > 0)
    assert v.motor_t_s[-1] == pytest.approx((2**32 + 5) / 1e6)
    np.testing.assert_allclose(v.motor_fraction[0], [1.0, 0.0, 0.25, 0.0])  # PWM below 1000 clips


def test_messages_of_other_systems_are_ignored(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path)
    stranger = mavlink.MAVLink(None, srcSystem=9, srcComponent=1)
    with writer:
        writer.write_frame(0, mavlink.MAVLink_local_position_ned_message(20, 1, 0, 0, 0, 0, 0).pack(mav))
        writer.write_frame(0, mavlink.MAVLink_local_position_ned_message(40, 9, 9, 9, 0, 0, 0).pack(stranger))
    assert read_tlog(tmp_path / "vehicle-2.tlog").t_s.tolist() == [0.02]


def test_sysid_comes_from_the_first_heartbeat_when_the_name_has_none(tmp_path: Path) -> None:
    writer, mav = _writer(tmp_path, "flight.tlog")
    with writer:
        writer.write_frame(0, mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3).pack(mav))
    assert read_tlog(tmp_path / "flight.tlog").sysid == 2


def test_missing_file_and_anonymous_log_are_user_errors(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="not found"):
        read_tlog(tmp_path / "vehicle-1.tlog")
    (tmp_path / "flight.tlog").write_bytes(b"")
    with pytest.raises(UserError, match="no HEARTBEAT"):
        read_tlog(tmp_path / "flight.tlog")


# --- The same telemetry as pymavlink's reader, on logs that are hard to read ------------------------
#
# The reference is the old reader (every message through ``mavutil.mavlink_connection(path)``), kept
# in benchmarks/tlog_read.py. Every array must be equal bit for bit, and events and parameters too.

_KEY = bytes(range(32))
_POSITION_HEADER = bytes([0xFD, 20, 0, 0, 0, 2, 1, 32])  # the vehicle's LOCAL_POSITION_NED, seq 0, MAVLink 2
_WALL_CLOCK_US = 1_765_000_000_000_000


def _vehicle_messages(step: int) -> list[mavlink.MAVLink_message]:
    """One 20 ms step of a vehicle's telemetry, with payloads that MAVLink 2 truncates."""
    ms = 20 * step
    messages = [
        # trailing zero fields: MAVLink 2 drops them from the payload
        mavlink.MAVLink_local_position_ned_message(ms, 0.1 * step, 0.0, -1.0, 0.5, 0.0, 0.0),
        mavlink.MAVLink_attitude_message(ms, 0.01, -0.02, 0.3, 0.0, 0.0, 0.0),
        mavlink.MAVLink_servo_output_raw_message(1000 * ms, 0, 1500, 1510, 1490, 1505, 0, 0, 0, 0),
        mavlink.MAVLink_attitude_quaternion_message(ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),  # not handled
    ]
    if step % 5 == 0:
        messages.append(mavlink.MAVLink_wind_message(90.0, 1.5, 0.0 if step % 2 else -0.2))
        # heading last and zero: truncated too
        messages.append(
            mavlink.MAVLink_global_position_int_message(ms, 435453000, 13675000, 160500, 500, 30, 0, -12, 0)
        )
    if step % 10 == 0:
        armed = 0 if step == 0 else mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        messages.append(mavlink.MAVLink_heartbeat_message(2, 3, armed, 4 * (step // 10 % 2), 4, 3))
        messages.append(mavlink.MAVLink_extended_sys_state_message(0, 1 + step // 10 % 2))
    if step == 3:
        messages.append(mavlink.MAVLink_statustext_message(2, b"crash: hit the ground", 0, 0))
        messages.append(mavlink.MAVLink_param_value_message(b"VEH_MASS_KG", 0.26, 9, 2, 0))
    return messages


def _records(steps: int = 30, *, wall_clock: bool = False, short_mavlink1: bool = True) -> list[bytes]:
    """A vehicle's log as records, packed by pymavlink: MAVLink 2, 1, signed, and another system's.

    ``short_mavlink1`` allows MAVLink 1 frames shorter than 12 bytes (and adds one after a MAVLink 2
    frame): pymavlink's first read after a MAVLink 2 frame (12 bytes) takes in part of the next
    record then.
    """
    rng = random.Random(0)
    vehicle = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    stranger = mavlink.MAVLink(None, srcSystem=9, srcComponent=1)
    signer = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    signer.signing.secret_key, signer.signing.sign_outgoing = _KEY, True
    records = []
    for step in range(steps):
        for message in _vehicle_messages(step):
            kind = rng.random()
            if kind < 0.15 and (short_mavlink1 or len(message.pack(vehicle, force_mavlink1=True)) >= 12):
                frame = message.pack(vehicle, force_mavlink1=True)
            elif kind < 0.25:
                frame = message.pack(signer)
            elif kind < 0.35:
                frame = message.pack(stranger)
            else:
                frame = message.pack(vehicle)
            stamp = struct.pack(">Q", _WALL_CLOCK_US + 20_000 * step if wall_clock else 0)
            records.append(stamp + frame)
        if step == 3 and short_mavlink1:
            request = mavlink.MAVLink_param_request_list_message(1, 1)
            records.append(stamp + request.pack(vehicle, force_mavlink1=True))
    return records


def _read_with_pymavlink(path: Path) -> VehicleTelemetry | None:
    """The reference reading; None where pymavlink's index pass raises AttributeError.

    The half-made connection stays open (``mavutil.mavfile_global`` holds it): closed here.
    """
    try:
        return read_tlog_pymavlink(path)
    except AttributeError:
        mavutil.mavfile_global.close()
    return None


def _assert_reads_as_pymavlink(tmp_path: Path, data: bytes) -> None:
    """The system id from the file name, from the first heartbeat, and given (the other system)."""
    for name, sysid in (("vehicle-2.tlog", None), ("flight.tlog", None), ("flight.tlog", 9)):
        path = tmp_path / name
        path.write_bytes(data)
        try:
            expected: VehicleTelemetry | str = read_tlog_pymavlink(path, sysid)
        except UserError as error:
            expected = str(error)
        try:
            got: VehicleTelemetry | str = read_tlog(path, sysid)
        except UserError as error:
            got = str(error)
        if isinstance(expected, str) or isinstance(got, str):
            assert got == expected
        else:
            assert differences(got, expected) == [], (name, sysid)


@pytest.mark.parametrize("short_mavlink1", [False, True])
def test_mavlink1_signed_and_other_systems_read_as_pymavlink_reads_them(
    tmp_path: Path, short_mavlink1: bool
) -> None:
    records = _records(short_mavlink1=short_mavlink1)
    _assert_reads_as_pymavlink(tmp_path, b"".join(records))
    v = read_tlog(tmp_path / "vehicle-2.tlog")
    assert 10 < len(v.t_s) < 30  # the other system's positions are not the vehicle's
    assert {r[8] for r in records} == {0xFD, 0xFE}  # MAVLink 2 and 1
    assert any(r[8] == 0xFD and r[10] & 0x01 for r in records)  # signed
    assert {r[13] for r in records if r[8] == 0xFD} == {2, 9}  # two systems


def test_a_gcs_heartbeat_first_names_the_gcs_as_pymavlink_did(tmp_path: Path) -> None:
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs)
    records = _records(short_mavlink1=False)
    _assert_reads_as_pymavlink(tmp_path, struct.pack(">Q", 0) + heartbeat + b"".join(records))
    assert read_tlog(tmp_path / "flight.tlog").sysid == 255


@pytest.mark.parametrize("wall_clock", [False, True])
@pytest.mark.parametrize("where", [1, 7, 40, 41, 90])
def test_garbage_between_records_reads_as_pymavlink_reads_it(
    tmp_path: Path, wall_clock: bool, where: int
) -> None:
    records = _records(wall_clock=wall_clock)
    records.insert(where, bytes([0x00, 0x17, 0xFD, 0x42, 0x99, 0xFE, 0x03, 0x55, 0x10, 0x20, 0x30]))
    _assert_reads_as_pymavlink(tmp_path, b"".join(records))
    assert len(read_tlog(tmp_path / "vehicle-2.tlog").t_s) > 10  # what follows the garbage is kept


@pytest.mark.parametrize("wall_clock", [False, True])
def test_corrupt_frames_read_as_pymavlink_reads_them(tmp_path: Path, wall_clock: bool) -> None:
    records = [bytearray(r) for r in _records(wall_clock=wall_clock)]
    records[5][-3] ^= 0x40  # a bad checksum
    records[12][10] |= 0x04  # an incompat flag MAVLink 2 does not define (or a MAVLink 1 sequence)
    records[20][15:18] = b"\xee\xee\x00"  # an id the dialect does not know
    records[33][9] += 3  # a length that runs into the next record
    _assert_reads_as_pymavlink(tmp_path, b"".join(records))


@pytest.mark.parametrize("garbage", [False, True])  # a clean log otherwise, or not
def test_a_far_stamp_after_bad_data_resynchronises_as_pymavlink_does(tmp_path: Path, garbage: bool) -> None:
    records = [bytearray(r) for r in _records(wall_clock=True, short_mavlink1=garbage)]
    position = next(k for k, r in enumerate(records) if k > 8 and r[8:16] == _POSITION_HEADER)
    # BAD_DATA, then a stamp four days later: pymavlink slides to the next plausible stamp, and loses
    # the position in between.
    records[position - 1][-3] ^= 0x01
    records[position][:8] = struct.pack(">Q", _WALL_CLOCK_US + 4 * 86_400_000_000)
    if garbage:
        records[40] = b"\x01\x02\x03" + records[40]
    _assert_reads_as_pymavlink(tmp_path, b"".join(records))


@pytest.mark.parametrize("cut", [1, 5, 8, 9, 10, 11, 20, -1])
def test_a_last_record_cut_short_reads_as_pymavlink_reads_it(tmp_path: Path, cut: int) -> None:
    records = _records()
    while records[-1][8:16] != _POSITION_HEADER:  # end on the vehicle's LOCAL_POSITION_NED
        records.pop()
    data = b"".join(records)
    _assert_reads_as_pymavlink(tmp_path, data[: len(data) - len(records[-1]) + cut % len(records[-1])])
    last_s = struct.unpack_from("<I", records[-1], 18)[0] / 1000
    t_s = read_tlog(tmp_path / "vehicle-2.tlog").t_s
    assert len(t_s) > 10 and t_s[-1] < last_s  # every position but the cut one


def test_a_short_frame_after_garbage_in_a_cut_last_record_reads_as_pymavlink_reads_it(tmp_path: Path) -> None:
    """A last record "cut short" by the length its garbage claims, which hides a whole 10-byte frame:
    pymavlink skips the garbage and returns that frame."""
    landed = mavlink.MAVLink_extended_sys_state_message(0, 3).pack(
        mavlink.MAVLink(None, srcSystem=2, srcComponent=1), force_mavlink1=True
    )
    data = b"".join(_records(short_mavlink1=False)) + struct.pack(">Q", 0) + b"\x55" + landed
    _assert_reads_as_pymavlink(tmp_path, data)
    assert read_tlog(tmp_path / "vehicle-2.tlog").landed_state[-1] == 3


def test_a_cut_first_message_of_its_type_reads_the_rest_where_pymavlink_raises(tmp_path: Path) -> None:
    """pymavlink's index pass fails on it (AttributeError): the one documented difference."""
    data = b"".join(_records(short_mavlink1=False))
    cut = struct.pack(">Q", 0) + mavlink.MAVLink_system_time_message(1, 2).pack(
        mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    )
    (tmp_path / "vehicle-2.tlog").write_bytes(data + cut[:-3])
    assert _read_with_pymavlink(tmp_path / "vehicle-2.tlog") is None
    (tmp_path / "whole.tlog").write_bytes(data)
    whole = read_tlog(tmp_path / "whole.tlog", sysid=2)
    assert differences(read_tlog(tmp_path / "vehicle-2.tlog"), whole) == []


def test_a_tlog_written_by_pymavlink_reads_as_pymavlink_reads_it(tmp_path: Path) -> None:
    """``mavfile.setup_logfile``: pymavlink logs what it receives, with wall-clock stamps."""
    source = tmp_path / "source.tlog"
    source.write_bytes(b"".join(_records()))
    connection = mavutil.mavlink_connection(str(source))
    connection.setup_logfile(str(tmp_path / "pymavlink.tlog"))
    while connection.recv_msg() is not None:
        pass
    connection.close()
    connection.logfile.close()
    _assert_reads_as_pymavlink(tmp_path, (tmp_path / "pymavlink.tlog").read_bytes())


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    damage=st.lists(
        st.tuples(
            st.integers(0, 10**6),
            st.sampled_from(["flip", "insert", "delete", "marker"]),
            st.binary(min_size=1, max_size=12),
        ),
        max_size=4,
    ),
    cut=st.integers(0, 60),
    wall_clock=st.booleans(),
    short_mavlink1=st.booleans(),
)
def test_any_damage_reads_as_pymavlink_reads_it(
    damage, cut: int, wall_clock: bool, short_mavlink1: bool
) -> None:
    data = bytearray(b"".join(_records(12, wall_clock=wall_clock, short_mavlink1=short_mavlink1)))
    for offset, how, junk in damage:
        at = offset % len(data)
        if how == "flip":
            data[at] ^= junk[0] or 1
        elif how == "insert":
            data[at:at] = junk
        elif how == "delete":
            del data[at : at + len(junk)]
        else:
            data[at] = 0xFD if junk[0] % 2 else 0xFE
    data = data[: len(data) - cut]
    with tempfile.TemporaryDirectory() as scratch:
        path = Path(scratch) / "vehicle-2.tlog"
        path.write_bytes(bytes(data))
        expected = _read_with_pymavlink(path)
        assume(expected is not None)  # pymavlink's index pass fails (see the test above)
        assert differences(read_tlog(path), expected) == []


# --- Frame helpers (protocols.mavlink_frames) ---------------------------------------------------------


@pytest.mark.parametrize("how", ["mavlink2", "mavlink1", "signed"])
def test_frame_size_and_checksum_of_pymavlink_frames(how: str) -> None:
    mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    if how == "signed":
        mav.signing.secret_key, mav.signing.sign_outgoing = _KEY, True
    for message in _vehicle_messages(10):
        frame = bytearray(message.pack(mav, force_mavlink1=how == "mavlink1"))
        assert mavlink_frames.frame_size(frame[0], frame[1], frame[2]) == len(frame)
        extra = message.crc_extra
        assert mavlink_frames.checksum_ok(bytes(frame), extra)
        assert not mavlink_frames.checksum_ok(bytes(frame), extra ^ 1)
        signature = mavlink_frames.SIGNATURE_BYTES if how == "signed" else 0
        for k in range(1, len(frame) - signature):  # every byte from the length to the checksum counts
            frame[k] ^= 0x10
            assert not mavlink_frames.checksum_ok(bytes(frame), extra)
            frame[k] ^= 0x10


def test_wire_dtype_unpacks_every_message_as_struct_does() -> None:
    rng = np.random.default_rng(7)
    for message_class in mavlink.mavlink_map.values():
        payload = rng.integers(0, 256, message_class.unpacker.size, dtype=np.uint8).tobytes()
        record = np.frombuffer(payload, dtype=mavlink_frames.wire_dtype(message_class))[0]
        fields = [np.atleast_1d(record[name]).tolist() for name in message_class.ordered_fieldnames]
        expected = [
            v.rstrip(b"\x00") if isinstance(v, bytes) else v for v in message_class.unpacker.unpack(payload)
        ]
        assert repr([v for field in fields for v in field]) == repr(expected), (
            message_class.msgname
        )  # NaN too
