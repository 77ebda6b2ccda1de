"""The tlog writer: pymavlink's record format, read back by pymavlink itself."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from gcs.results.logs import TlogWriter, sysid_of_tlog, tlog_path
from protocols.mavlink_dialect import mavlink, mavutil


def _decoded(sysid: int, *messages: mavlink.MAVLink_message) -> list[mavlink.MAVLink_message]:
    """Messages as a link hands them over: packed by the vehicle, parsed by the GCS."""
    sender = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    receiver = mavlink.MAVLink(None)
    data = b"".join(bytes(m.pack(sender)) for m in messages)
    return receiver.parse_buffer(data)


def _attitude(ms: int) -> mavlink.MAVLink_attitude_message:
    return mavlink.MAVLink_attitude_message(ms, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03)


def test_records_are_big_endian_microseconds_then_the_frame_as_received(tmp_path: Path) -> None:
    (msg,) = _decoded(3, _attitude(1234))
    with TlogWriter(tmp_path / "a.tlog", clock_us=lambda: 1_700_000_000_123_457) as writer:
        writer.write(msg)
    data = (tmp_path / "a.tlog").read_bytes()
    (stamp,) = struct.unpack(">Q", data[:8])
    assert stamp == 1_700_000_000_123_456  # the two low bits are pymavlink's link id, cleared
    assert data[8:] == bytes(msg.get_msgbuf())


def test_pymavlink_reads_back_every_message_with_its_fields(tmp_path: Path) -> None:
    clock = iter(range(1_000_000, 2_000_000, 20_000))
    sent = [_attitude(20 * k) for k in range(50)]
    with TlogWriter(tmp_path / "v.tlog", clock_us=lambda: next(clock)) as writer:
        for msg in _decoded(2, *sent):
            writer.write(msg)
    log = mavutil.mavlink_connection(str(tmp_path / "v.tlog"))
    read = []
    while (msg := log.recv_match(type="ATTITUDE")) is not None:
        read.append(msg)
    log.close()
    assert [m.time_boot_ms for m in read] == [m.time_boot_ms for m in sent]
    assert all(m.get_srcSystem() == 2 for m in read)
    assert read[0].pitch == pytest.approx(-0.2)
    assert read[1]._timestamp == pytest.approx(1.02)  # the record stamp, in seconds


def test_bad_data_is_not_logged(tmp_path: Path) -> None:
    bad = mavlink.MAVLink_bad_data(b"\x00\x01", "junk")
    with TlogWriter(tmp_path / "b.tlog") as writer:
        writer.write(bad)
        assert writer.count == 0
    assert (tmp_path / "b.tlog").read_bytes() == b""


@pytest.mark.parametrize(
    ("name", "sysid"),
    [
        ("vehicle-1.tlog", 1),
        ("vehicle-42.tlog", 42),
        ("vehicle-x.tlog", None),
        ("vehicle-3.log", None),
        ("a.tlog", None),
    ],
)
def test_file_names_carry_the_system_id(name: str, sysid: int | None) -> None:
    assert sysid_of_tlog(name) == sysid
    if sysid is not None:
        assert tlog_path("run", sysid) == Path("run") / name
