"""The lean framer and decoder against pymavlink, for what the GCS link sends and decodes."""

from __future__ import annotations

import inspect

import pytest

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_framing import Framer, decode_frame, decode_frame_values

GCS_SENDS = [
    mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3),
    mavlink.MAVLink_command_long_message(1, 1, 511, 0, 32.0, 20000.0, 0, 0, 0, 0, 0),
    mavlink.MAVLink_param_request_read_message(1, 1, b"VEH_MASS_KG", -1),
    mavlink.MAVLink_set_attitude_target_message(5020, 1, 1, 7, (0.99, 0.01, -0.02, 0.1), 0, 0, 0, 0.41),
    mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0b1000_0111, (1.0, 0.0, 0.0, 0.0), 0, 0, 0, 0.0),
]

VEHICLE_SENDS = [
    mavlink.MAVLink_local_position_ned_message(5020, 1.5, -2.25, -10.0, 0.1, 0.0, 0.0),  # zeros at the end
    mavlink.MAVLink_attitude_message(5020, 0.01, -0.02, 1.2, 0.0, 0.0, 0.0),
    mavlink.MAVLink_statustext_message(4, b"Crash: vertical speed 3.2 m/s"),
    mavlink.MAVLink_param_value_message(b"VEH_THR_MAX_N", 7.74, mavlink.MAV_PARAM_TYPE_REAL32, 40, 3),
    mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0),
    mavlink.MAVLink_heartbeat_message(2, 3, 0b1000_0001, 4, 4, 3),
]


def _pymavlink_frames(messages: list[mavlink.MAVLink_message], system: int, component: int) -> list[bytes]:
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
    frames = []
    for message in messages:
        frames.append(bytes(message.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return frames


def test_the_framer_gives_pymavlinks_bytes_for_everything_the_gcs_sends() -> None:
    framer = Framer(255, 190)
    assert [framer.frame(m) for m in GCS_SENDS] == _pymavlink_frames(GCS_SENDS, 255, 190)


@pytest.mark.parametrize("message", VEHICLE_SENDS, ids=lambda m: m.get_type())
def test_decode_frame_makes_the_message_pymavlink_makes(message: mavlink.MAVLink_message) -> None:
    frame = _pymavlink_frames([message], 2, 1)[0]
    expected = mavlink.MAVLink(None).decode(bytearray(frame))
    decoded = decode_frame(frame)
    assert decoded is not None
    assert type(decoded) is type(expected)
    assert decoded.to_dict() == expected.to_dict()
    assert (decoded.get_srcSystem(), decoded.get_srcComponent(), decoded.get_seq()) == (2, 1, 0)
    assert bytes(decoded.get_msgbuf()) == frame
    assert decoded.get_crc() == expected.get_crc()


def test_decode_frame_leaves_to_pymavlink_what_it_cannot_judge() -> None:
    good = _pymavlink_frames([VEHICLE_SENDS[0]], 2, 1)[0]
    bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
    signed = bytes([good[0], good[1], 0x01]) + good[3:]
    cut = good[:-3]
    unknown = bytes([good[0], good[1], 0, 0, 0, 2, 1, 0xFF, 0xFF, 0xFF]) + good[10:]
    mav1 = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    mav1.WIRE_PROTOCOL_VERSION = "1.0"
    v1 = bytes(VEHICLE_SENDS[1].pack(mav1, force_mavlink1=True))
    for frame in (bad_crc, signed, cut, unknown, v1, b""):
        assert decode_frame(frame) is None


def _constructor_values(message: mavlink.MAVLink_message) -> dict[str, object]:
    """What ``message`` was made from, by constructor name (char arrays as raw bytes)."""
    names = list(inspect.signature(type(message).__init__).parameters)[1:]
    return {name: getattr(message, f"_{name}_raw", getattr(message, name)) for name in names}


@pytest.mark.parametrize("message", VEHICLE_SENDS + GCS_SENDS, ids=lambda m: m.get_type())
def test_decode_frame_values_gives_the_fields_decode_frame_builds_its_message_from(
    message: mavlink.MAVLink_message,
) -> None:
    frame = _pymavlink_frames([message], 2, 1)[0]
    decoded = decode_frame_values(frame)
    assert decoded is not None
    message_class, values = decoded
    assert message_class is type(message)
    expected = decode_frame(frame)
    assert values._asdict() == _constructor_values(expected)
    assert message_class(*values).to_dict() == expected.to_dict()


def test_decode_frame_values_refuses_what_decode_frame_refuses() -> None:
    good = _pymavlink_frames([GCS_SENDS[3]], 255, 190)[0]
    bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
    signed = bytes([good[0], good[1], 0x01]) + good[3:]
    long_header = bytes([good[0], good[1] + 1]) + good[2:]
    unknown = good[:7] + bytes([0xFF, 0xFF, 0xFF]) + good[10:]
    for frame in (bad_crc, signed, long_header, unknown, good[:-1], good[:11], b""):
        assert decode_frame(frame) is None
        assert decode_frame_values(frame) is None
