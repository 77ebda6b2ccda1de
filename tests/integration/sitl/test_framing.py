"""The lean framer gives byte-for-byte pymavlink's frames, for every message the SITL sends, and the
lean deframers pymavlink's messages (or their fields) for the chunks they accept, and refuse every
other chunk."""

from __future__ import annotations

import numpy as np
import pytest

from protocols.frames import GeoPoint
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_framing import Framer, decode_whole_frame_values
from protocols.world import World
from sitl import messages
from sitl.factory import build_fleet
from sitl.wire import homes_at, wire_state

pytestmark = pytest.mark.integration

_HOME = GeoPoint(World().home.lat_deg, World().home.lon_deg, World().home.alt_m)


def _all_outgoing_messages() -> list[mavlink.MAVLink_message]:
    fleet = build_fleet(2, World())
    fleet.arm(0)
    fleet.step(200_000)
    wire = wire_state(
        fleet.telemetry(), homes_at(_HOME, fleet.start_pos_enu_m), fleet.get_param("VEH_OMEGA_MAX")
    )
    streamed = [messages.build(name, wire, i) for name in messages.TELEMETRY for i in range(2)]
    return [
        *streamed,
        mavlink.MAVLink_heartbeat_message(*messages.heartbeat(wire, 0, critical=True)),
        messages.autopilot_version(1),
        messages.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Crash: hit the ground at 4.2 m/s"),
        mavlink.MAVLink_command_ack_message(400, 2, 0, 0, 255, 190),
        mavlink.MAVLink_param_value_message(b"VEH_MASS_KG", 0.26, 9, 41, 0),
        mavlink.MAVLink_message_interval_message(30, 20000),
        mavlink.MAVLink_file_transfer_protocol_message(0, 255, 190, list(np.arange(251) % 256)),
    ]


def test_framer_matches_pymavlink_pack() -> None:
    reference = mavlink.MAVLink(None, 7, 1)
    framer = Framer(7, 1)
    outgoing = _all_outgoing_messages()
    assert {m.get_type() for m in outgoing} >= set(messages.TELEMETRY)
    for _ in range(2):  # twice round, so sequence numbers pass 255 and wrap the same way
        for message in outgoing * 10:
            expected = message.pack(reference)
            reference.seq = (reference.seq + 1) % 256
            assert framer.frame(message) == expected, message.get_type()
    decoded = mavlink.MAVLink(None).parse_buffer(b"".join(framer.frame(m) for m in outgoing))
    assert [m.get_type() for m in decoded] == [m.get_type() for m in outgoing]


def test_framing_from_fields_matches_pymavlink_pack() -> None:
    fleet = build_fleet(2, World())
    fleet.arm(0)
    fleet.step(200_000)
    wire = wire_state(
        fleet.telemetry(), homes_at(_HOME, fleet.start_pos_enu_m), fleet.get_param("VEH_OMEGA_MAX")
    )
    reference = mavlink.MAVLink(None, 7, 1)
    framer = Framer(7, 1)
    extra = [
        (mavlink.MAVLink_heartbeat_message, messages.heartbeat(wire, 1, critical=True)),
        (mavlink.MAVLink_statustext_message, (mavlink.MAV_SEVERITY_INFO, b"Landed")),  # char array
    ]
    streamed = [(cls, fields(wire, i)) for cls, fields in messages.TELEMETRY.values() for i in range(2)]
    for message_class, fields in [*streamed, *extra]:
        expected = message_class(*fields).pack(reference)
        reference.seq = (reference.seq + 1) % 256
        assert framer.frame_fields(message_class, fields) == expected, message_class.msgname


_SETPOINT_IDS = frozenset({mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET})


def _setpoints(count: int, seed: int) -> tuple[bytes, list[mavlink.MAVLink_message]]:
    """``count`` SET_ATTITUDE_TARGET frames from one GCS (some with trailing zero bytes cut)."""
    rng = np.random.default_rng(seed)
    sender = mavlink.MAVLink(None, 255, 190)
    frames = []
    for k in range(count):
        q = [float(v) for v in rng.normal(size=4)]
        thrust = 0.0 if k % 2 else float(rng.uniform())  # thrust 0, mask 0, target 0: a short payload
        mask, target = (0, 0) if k % 2 else (7, 3)
        frames.append(
            sender.set_attitude_target_encode(20 * k, target, 1, mask, q, 0.0, 0.0, 0.0, thrust).pack(sender)
        )
    return b"".join(frames), mavlink.MAVLink(None).parse_buffer(b"".join(frames))


def _signed(data: bytes) -> bytes:
    return data[:2] + bytes((data[2] | mavlink.MAVLINK_IFLAG_SIGNED,)) + data[3:] + bytes(13)


_MANGLES = [
    lambda d: d[:-1],  # the last frame is cut short
    lambda d: d[:5],  # only part of a header
    lambda d: d[:-3] + bytes((d[-3] ^ 1,)) + d[-2:],  # a payload bit flipped: bad CRC
    _signed,
    lambda d: b"\x00" + d,  # a stray byte first
    lambda d: d + Framer(255, 190).frame(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)),  # another type
    lambda d: _mavlink1_setpoint() + d,  # a MAVLink 1 frame first
]


def test_values_deframer_gives_pymavlinks_fields_for_whole_setpoint_frames() -> None:
    data, expected = _setpoints(6, seed=3)
    decoded = decode_whole_frame_values(data, _SETPOINT_IDS)
    assert decoded is not None
    assert len(decoded) == len(expected) == 6
    for (message_class, values), theirs in zip(decoded, expected, strict=True):
        assert message_class is type(theirs)
        assert {"mavpackettype": theirs.get_type(), **values._asdict()} == theirs.to_dict()


@pytest.mark.parametrize("mangle", _MANGLES)
def test_values_deframer_refuses_every_other_chunk(mangle) -> None:
    data, _ = _setpoints(3, seed=2)
    assert decode_whole_frame_values(mangle(data), _SETPOINT_IDS) is None


def _mavlink1_setpoint() -> bytes:
    sender = mavlink.MAVLink(None, 255, 190)
    message = sender.set_attitude_target_encode(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5)
    return message.pack(sender, force_mavlink1=True)
