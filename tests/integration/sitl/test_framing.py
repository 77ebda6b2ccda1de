"""The lean framer gives byte-for-byte pymavlink's frames, for every message the SITL sends."""

from __future__ import annotations

import numpy as np
import pytest

from protocols.frames import GeoPoint
from protocols.mavlink_dialect import mavlink
from protocols.world import World
from sitl import messages
from sitl.factory import build_fleet
from sitl.framing import Framer
from sitl.wire import wire_state

pytestmark = pytest.mark.integration

_HOME = GeoPoint(World().home.lat_deg, World().home.lon_deg, World().home.alt_m)


def _all_outgoing_messages() -> list[mavlink.MAVLink_message]:
    fleet = build_fleet(2, World())
    fleet.arm(0)
    fleet.step(200_000)
    wire = wire_state(fleet.telemetry(), _HOME, fleet.get_param("VEH_OMEGA_MAX"))
    streamed = [builder(wire, i) for builder in messages.TELEMETRY_BUILDERS.values() for i in range(2)]
    return [
        *streamed,
        messages.heartbeat(wire, 0, critical=True),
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
    assert {m.get_type() for m in outgoing} >= set(messages.TELEMETRY_BUILDERS)
    for _ in range(2):  # twice round, so sequence numbers pass 255 and wrap the same way
        for message in outgoing * 10:
            expected = message.pack(reference)
            reference.seq = (reference.seq + 1) % 256
            assert framer.frame(message) == expected, message.get_type()
    decoded = mavlink.MAVLink(None).parse_buffer(b"".join(framer.frame(m) for m in outgoing))
    assert [m.get_type() for m in decoded] == [m.get_type() for m in outgoing]
