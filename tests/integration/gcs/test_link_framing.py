"""The link's own framing: undecoded frames logged as received, frames split across reads, bad frames."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from gcs.vehicle.link import RawFrame, Received, VehicleLink
from protocols.mavlink_dialect import mavlink

pytestmark = pytest.mark.integration

VEHICLE = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
ATTITUDE_ID = mavlink.MAVLINK_MSG_ID_ATTITUDE


def _frame(message: mavlink.MAVLink_message) -> bytes:
    return bytes(message.pack(VEHICLE))


def _attitude(t_ms: int) -> bytes:
    return _frame(mavlink.MAVLink_attitude_message(t_ms, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0))


def _servo(t_us: int) -> bytes:
    return _frame(mavlink.MAVLink_servo_output_raw_message(t_us, 0, 1500, 1510, 1520, 1530, 0, 0, 0, 0))


class Datagrams:
    """A UDP link to which the test sends datagrams, and everything its sink received."""

    def __init__(self) -> None:
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind(("127.0.0.1", 0))
        self.port = probe.getsockname()[1]
        probe.close()
        self.sink: list[Received] = []
        self.link = VehicleLink(f"udpin:127.0.0.1:{self.port}", name="vehicle 2", sink=self.sink.append)
        self.sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, data: bytes, decode: set[int] | None = None) -> list[Received]:
        """Send one datagram and return what one read of it gave."""
        self.sender.sendto(data, ("127.0.0.1", self.port))
        assert self.link.wait_readable(5.0), "the datagram never arrived"
        return self.link.read(decode)

    def close(self) -> None:
        self.link.close()
        self.sender.close()


@pytest.fixture
def udp() -> Iterator[Datagrams]:
    datagrams = Datagrams()
    yield datagrams
    datagrams.close()


def test_only_asked_for_ids_are_decoded_and_every_frame_is_logged_as_received(udp: Datagrams) -> None:
    attitude, servo = _attitude(20), _servo(20000)
    received = udp.send(attitude + servo, decode={ATTITUDE_ID})
    assert [m.get_type() for m in received] == ["ATTITUDE", "SERVO_OUTPUT_RAW"]
    assert isinstance(received[0], mavlink.MAVLink_attitude_message)
    assert received[0].pitch == pytest.approx(-0.2)
    assert isinstance(received[1], RawFrame)
    assert received[1].get_srcSystem() == 2 and received[1].get_msgId() == 36
    assert [bytes(m.get_msgbuf()) for m in udp.sink] == [attitude, servo]
    assert udp.link.bad_frames == 0


def test_without_a_decode_set_every_message_is_decoded(udp: Datagrams) -> None:
    received = udp.send(_attitude(20) + _servo(20000))
    assert [type(m) for m in received] == [
        mavlink.MAVLink_attitude_message,
        mavlink.MAVLink_servo_output_raw_message,
    ]


def test_a_frame_split_across_reads_is_completed_by_the_next(udp: Datagrams) -> None:
    first, second = _servo(20000), _attitude(40)
    assert udp.send(first[:7], decode={ATTITUDE_ID}) == []
    received = udp.send(first[7:] + second, decode={ATTITUDE_ID})
    assert [m.get_type() for m in received] == ["SERVO_OUTPUT_RAW", "ATTITUDE"]
    assert bytes(received[0].get_msgbuf()) == first
    assert udp.link.bad_frames == 0


@pytest.mark.parametrize("decoded", [True, False], ids=["decoded", "undecoded"])
def test_garbage_and_bad_crcs_are_counted_and_dropped_and_the_stream_resynchronises(
    udp: Datagrams, decoded: bool
) -> None:
    broken = bytearray(_servo(20000))
    broken[-1] ^= 0xFF
    decode = {ATTITUDE_ID, 36} if decoded else {ATTITUDE_ID}
    received = udp.send(b"\x00\x11garbage" + bytes(broken) + _attitude(40), decode=decode)
    assert [m.get_type() for m in received] == ["ATTITUDE"]
    assert udp.link.bad_frames == 2  # the garbage run and the broken frame
    assert [m.get_type() for m in udp.sink] == ["ATTITUDE"]


def test_an_unknown_message_id_is_counted_and_not_logged(udp: Datagrams) -> None:
    frame = bytearray(_attitude(20))
    frame[7:10] = (0xFF, 0xFF, 0x00)  # id 65535: not in the dialect (its CRC cannot be checked)
    received = udp.send(bytes(frame) + _attitude(40), decode=set())
    assert [m.get_type() for m in received] == ["ATTITUDE"]
    assert udp.link.bad_frames == 1
    assert len(udp.sink) == 1


def test_sent_frames_are_numbered_in_sequence_and_decode_as_sent() -> None:
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    link = VehicleLink(f"tcp:127.0.0.1:{port}", name="vehicle 2")
    vehicle, _ = listener.accept()
    try:
        sent = [
            mavlink.MAVLink_set_attitude_target_message(t_ms, 2, 1, 7, (1.0, 0.0, 0.0, 0.0), 0, 0, 0, 0.5)
            for t_ms in (20, 40, 60)
        ]
        for message in sent:
            link.send(message)
        reader = mavlink.MAVLink(None)
        received: list[mavlink.MAVLink_message] = []
        vehicle.settimeout(5.0)
        while len(received) < len(sent):
            received += reader.parse_buffer(vehicle.recv(4096)) or []
        assert [m.get_seq() for m in received] == [0, 1, 2]
        assert [(m.get_srcSystem(), m.get_srcComponent()) for m in received] == [(255, 190)] * 3
        assert [m.time_boot_ms for m in received] == [20, 40, 60]
    finally:
        link.close()
        vehicle.close()
        listener.close()
