"""Well-formed packets carrying values no reply field can hold are refused, and every vehicle
serves on.

One MAV_CMD_GET_MESSAGE_INTERVAL with param1 70000 used to make the MESSAGE_INTERVAL reply
overflow its uint16 ``message_id`` in the framer's ``struct.pack``, and the exception ended the
simulator's loop: every vehicle of the swarm went silent. These cases go over TCP to vehicle 1 of
two; both must answer afterwards, and no handler may have raised (the fixture checks).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import PARAM_MASS_KG
from tests.integration.sitl.conftest import RunningSimulator, read_param, tcp_client, wait_for

pytestmark = pytest.mark.integration

_GET = mavlink.MAV_CMD_GET_MESSAGE_INTERVAL
_SET = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
_REQUEST = mavlink.MAV_CMD_REQUEST_MESSAGE
_ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE

# Each case: command, its first parameters, the parameter the refusal must name.
_OVERFLOWS: dict[str, tuple[int, tuple[float, ...], str]] = {
    "get interval of id 70000": (_GET, (70_000,), "param1"),
    "get interval of id -1": (_GET, (-1,), "param1"),
    "get interval of id 1e10": (_GET, (1e10,), "param1"),
    "get interval of id NaN": (_GET, (math.nan,), "param1"),
    "get interval of id inf": (_GET, (math.inf,), "param1"),
    "set interval 3e9 us": (_SET, (_ATTITUDE, 3e9), "param2"),
    "set interval 2^31 us": (_SET, (_ATTITUDE, 2.0**31), "param2"),
    "set interval -2 us": (_SET, (_ATTITUDE, -2), "param2"),
    "set interval NaN": (_SET, (_ATTITUDE, math.nan), "param2"),
    "set interval inf": (_SET, (_ATTITUDE, math.inf), "param2"),
    "set interval -inf": (_SET, (_ATTITUDE, -math.inf), "param2"),
    "set interval of id 1e9": (_SET, (1e9, 1000), "param1"),
    "request message 1e9": (_REQUEST, (1e9,), "param1"),
    "request message -5": (_REQUEST, (-5,), "param1"),
    "request message NaN": (_REQUEST, (math.nan,), "param1"),
}


@pytest.fixture
def swarm(sitl_factory: Any) -> Iterator[tuple[RunningSimulator, list[Any]]]:
    """Two vehicles (idle, real-time pacing) and a TCP client on each."""
    running = sitl_factory(2, speedup=5.0)
    links = [tcp_client(running, index) for index in range(2)]
    yield running, links
    for link in links:
        link.close()


def _every_vehicle_serves(running: RunningSimulator, links: list[Any]) -> None:
    for index, link in enumerate(links):
        assert read_param(link, index + 1, PARAM_MASS_KG) > 0.0
    assert running.serving()


def _send(link: Any, kind: str, command_id: int, params: tuple[float, ...]) -> None:
    """COMMAND_LONG, or COMMAND_INT with the same params 1–4 (x, y, z left 0)."""
    values = [*params, *([0.0] * (7 - len(params)))]
    if kind == "long":
        link.mav.command_long_send(1, 1, command_id, 0, *values)
    else:
        link.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL, command_id, 0, 0, *values[:4], 0, 0, 0.0)


@pytest.mark.parametrize("kind", ["long", "int"])
@pytest.mark.parametrize("case", sorted(_OVERFLOWS))
def test_an_overflowing_command_is_denied_and_every_vehicle_serves_on(
    swarm: tuple[RunningSimulator, list[Any]], case: str, kind: str
) -> None:
    running, links = swarm
    command_id, params, named = _OVERFLOWS[case]
    _send(links[0], kind, command_id, params)
    ack = wait_for(links[0], "COMMAND_ACK", lambda m: m.command == command_id)
    assert ack.result == mavlink.MAV_RESULT_DENIED, case
    text = wait_for(links[0], "STATUSTEXT").text
    assert f"{named} " in text, text
    assert running.counters(0).rejected_commands == 1
    _every_vehicle_serves(running, links)


def _odd_but_well_formed() -> list[mavlink.MAVLink_message]:
    """Extreme values in every field a reply might copy from a request."""
    name = PARAM_MASS_KG.encode()
    return [
        mavlink.MAVLink_param_request_read_message(1, 1, b"", 32767),
        mavlink.MAVLink_param_request_read_message(1, 1, b"\xff\xfe\x80 not ascii", -2),
        mavlink.MAVLink_param_request_read_message(1, 1, b"", -32768),
        mavlink.MAVLink_param_set_message(1, 1, name, math.nan, mavlink.MAV_PARAM_TYPE_REAL32),
        mavlink.MAVLink_param_set_message(1, 1, name, math.inf, 255),
        mavlink.MAVLink_param_set_message(1, 1, b"\xff\xfe\x80 not ascii", 1.0, 0),
        mavlink.MAVLink_param_request_list_message(1, 255),
        mavlink.MAVLink_request_data_stream_message(1, 1, 255, 65535, 255),
        mavlink.MAVLink_request_data_stream_message(1, 1, 0, 65535, 1),
        mavlink.MAVLink_request_data_stream_message(1, 1, 0, 0, 1),
        mavlink.MAVLink_set_mode_message(1, 255, 2**32 - 1),
        mavlink.MAVLink_command_long_message(1, 1, 65535, 255, *([math.inf] * 7)),
        mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_DO_SET_MODE, 255, 1e30, -1e30, 0, 0, 0, 0, 0
        ),
        mavlink.MAVLink_command_long_message(
            1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1e30, 1e30, 0, 0, 0, 0, 0
        ),
        mavlink.MAVLink_command_int_message(
            1, 255, 255, _REQUEST, 255, 255, 148, 0, 0, 0, 2**31 - 1, -(2**31), -1e38
        ),
        mavlink.MAVLink_file_transfer_protocol_message(255, 1, 255, [255] * 251),
        mavlink.MAVLink_heartbeat_message(255, 255, 255, 2**32 - 1, 255, 3),
        mavlink.MAVLink_command_ack_message(65535, 255, 255, -(2**31), 1, 1),
    ]


def test_extreme_values_in_every_copied_field_leave_every_vehicle_serving(
    swarm: tuple[RunningSimulator, list[Any]],
) -> None:
    running, links = swarm
    for message in _odd_but_well_formed():
        links[0].mav.send(message)
    # The last command answered means all before it were handled (one TCP stream, in order).
    ack = wait_for(links[0], "COMMAND_ACK", lambda m: m.command == _REQUEST)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    counters = running.counters(0)
    assert counters.rejected_params == 6  # three unknown reads, three refused sets
    assert counters.rejected_commands == 4  # the unknown command, both bad modes, the bad arm flag
    _every_vehicle_serves(running, links)
