"""Bad input is refused, counted, and the vehicle keeps answering; TCP clients may reconnect."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID, PARAM_MASS_KG
from tests.integration.sitl.conftest import command, read_param, tcp_client, wait_for

pytestmark = pytest.mark.integration

_IGNORE_RATES = 0b0000_0111
_LEVEL = [1.0, 0.0, 0.0, 0.0]
_DENIED = mavlink.MAV_RESULT_DENIED


def _encoder() -> mavlink.MAVLink:
    return mavlink.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID)


def _frame(message: mavlink.MAVLink_message) -> bytes:
    return message.pack(_encoder())


def _ping_frame() -> bytes:
    return _frame(mavlink.MAVLink_param_request_read_message(1, 1, PARAM_MASS_KG.encode(), -1))


def _bad_crc() -> bytes:
    frame = bytearray(_ping_frame())
    frame[-1] ^= 0xFF
    return bytes(frame)


def _unknown_message_id() -> bytes:
    payload = b"\x01\x02\x03"
    msg_id = 0xEA5F  # 59999: not in any dialect
    header = struct.pack(
        "<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, GCS_SYSTEM_ID, GCS_COMPONENT_ID, msg_id, 0
    )
    return header + payload + b"\x00\x00"


def _setpoint(q: list[float], thrust: float, type_mask: int = _IGNORE_RATES, **rates: float) -> bytes:
    return _frame(
        mavlink.MAVLink_set_attitude_target_message(
            0,
            1,
            1,
            type_mask,
            q,
            rates.get("roll", 0.0),
            rates.get("pitch", 0.0),
            rates.get("yaw", 0.0),
            thrust,
        )
    )


# Each case: raw bytes to send, the counter it must raise.
_FRAME_CASES: dict[str, tuple[Callable[[], bytes], str]] = {
    "garbage bytes": (lambda: b"\x00\x11garbage\x42" * 4, "bad_frames"),
    "bad CRC": (_bad_crc, "bad_frames"),
    "truncated frame": (lambda: _ping_frame()[:9], "bad_frames"),
    "unknown message id": (_unknown_message_id, "unknown_messages"),
    "another target system": (
        lambda: _frame(mavlink.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)),
        "wrong_target",
    ),
    "NaN quaternion": (lambda: _setpoint([math.nan, 0.0, 0.0, 0.0], 0.5), "rejected_setpoints"),
    "non-unit quaternion": (lambda: _setpoint([0.5, 0.0, 0.0, 0.0], 0.5), "rejected_setpoints"),
    "thrust above 1": (lambda: _setpoint(_LEVEL, 1.5), "rejected_setpoints"),
    "thrust below 0": (lambda: _setpoint(_LEVEL, -0.1), "rejected_setpoints"),
    "NaN thrust": (lambda: _setpoint(_LEVEL, math.nan), "rejected_setpoints"),
    "body-rate command": (lambda: _setpoint(_LEVEL, 0.5, type_mask=0, roll=0.3), "rejected_setpoints"),
}


@pytest.fixture
def vehicle(sitl_factory: Any) -> Iterator[tuple[Any, Any]]:
    """A one-vehicle SITL (idle, real-time pacing) and a TCP client connected to it."""
    running = sitl_factory(1, speedup=5.0)
    link = tcp_client(running, 0)
    yield running, link
    link.close()


@pytest.mark.parametrize("case", sorted(_FRAME_CASES))
def test_bad_frames_are_counted_and_the_vehicle_still_answers(vehicle: tuple[Any, Any], case: str) -> None:
    running, link = vehicle
    make_bytes, counter = _FRAME_CASES[case]
    before = getattr(running.counters(0), counter)
    link.write(make_bytes())
    # A truncated frame swallows the start of what follows; the parser resynchronises.
    for _ in range(3):
        link.write(_ping_frame())
    wait_for(link, "PARAM_VALUE", lambda m: m.param_id == PARAM_MASS_KG)
    assert getattr(running.counters(0), counter) > before
    assert read_param(link, 1, PARAM_MASS_KG) > 0.0


@pytest.mark.parametrize(
    ("name", "command_id", "params", "result"),
    [
        ("unknown command", 31999, (), mavlink.MAV_RESULT_UNSUPPORTED),
        ("unknown mode", mavlink.MAV_CMD_DO_SET_MODE, (1, 99), mavlink.MAV_RESULT_DENIED),
        ("non-custom mode", mavlink.MAV_CMD_DO_SET_MODE, (0, 4), mavlink.MAV_RESULT_DENIED),
        ("takeoff while disarmed", mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, 5), None),
        ("takeoff to NaN", mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, math.nan), _DENIED),
        ("arm with param1 2", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (2,), mavlink.MAV_RESULT_DENIED),
        ("NaN in param1", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (math.nan,), mavlink.MAV_RESULT_DENIED),
        ("interval of unknown message", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (9999, 1000), _DENIED),
    ],
)
def test_refused_commands_are_acked_with_failure(
    vehicle: tuple[Any, Any], name: str, command_id: int, params: tuple[float, ...], result: int | None
) -> None:
    running, link = vehicle
    before = running.counters(0).rejected_commands
    ack = command(link, 1, command_id, *params)
    if result is None:
        assert ack.result != mavlink.MAV_RESULT_ACCEPTED, name
    else:
        assert ack.result == result, name
    assert running.counters(0).rejected_commands == before + 1
    assert read_param(link, 1, PARAM_MASS_KG) > 0.0


def test_set_mode_message_with_unknown_mode_is_refused(vehicle: tuple[Any, Any]) -> None:
    running, link = vehicle
    before = running.counters(0).rejected_commands
    link.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 42)
    ack = wait_for(link, "COMMAND_ACK", lambda m: m.command == 11)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    wait_for(link, "STATUSTEXT", lambda m: "unknown mode" in m.text)
    assert running.counters(0).rejected_commands == before + 1


def test_parameter_protocol_and_refused_parameters(vehicle: tuple[Any, Any]) -> None:
    running, link = vehicle
    link.mav.param_request_list_send(1, 1)
    first = wait_for(link, "PARAM_VALUE", lambda m: m.param_index == 0)
    count = first.param_count
    seen = {first.param_index}
    while len(seen) < count:
        seen.add(wait_for(link, "PARAM_VALUE").param_index)
    assert first.param_type == mavlink.MAV_PARAM_TYPE_REAL32
    link.mav.param_request_read_send(1, 1, b"", count - 1)
    assert wait_for(link, "PARAM_VALUE", lambda m: m.param_index == count - 1).param_count == count
    mass = read_param(link, 1, PARAM_MASS_KG)
    link.mav.param_set_send(1, 1, PARAM_MASS_KG.encode(), mass * 1.1, mavlink.MAV_PARAM_TYPE_REAL32)
    new = wait_for(link, "PARAM_VALUE", lambda m: m.param_id == PARAM_MASS_KG)
    assert new.param_value == pytest.approx(mass * 1.1, rel=1e-6)
    rejected = running.counters(0).rejected_params
    link.mav.param_set_send(1, 1, PARAM_MASS_KG.encode(), -1.0, mavlink.MAV_PARAM_TYPE_REAL32)
    unchanged = wait_for(link, "PARAM_VALUE", lambda m: m.param_id == PARAM_MASS_KG)
    assert unchanged.param_value == pytest.approx(mass * 1.1, rel=1e-6)
    link.mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    link.mav.param_request_read_send(1, 1, b"", count + 5)
    read_param(link, 1, PARAM_MASS_KG)
    assert running.counters(0).rejected_params == rejected + 3


def test_streams_follow_set_message_interval_and_request_message(vehicle: tuple[Any, Any]) -> None:
    _running, link = vehicle
    ack = command(link, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    ack = command(link, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE)
    assert wait_for(link, "MESSAGE_INTERVAL").interval_us == -1
    # Once the ACK is in, no ATTITUDE may follow until one is requested.
    heartbeats = 0
    while heartbeats < 2:
        message = wait_for(link, ["HEARTBEAT", "ATTITUDE"])
        assert message.get_type() == "HEARTBEAT"
        heartbeats += 1
    command(link, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_ATTITUDE)
    wait_for(link, "ATTITUDE")
    ack = command(link, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    version = wait_for(link, "AUTOPILOT_VERSION")
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert not version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_FTP
    command(link, 1, mavlink.MAV_CMD_GET_HOME_POSITION)
    wait_for(link, "HOME_POSITION")


def test_tcp_client_can_disconnect_mid_frame_and_reconnect(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=5.0)
    for _ in range(3):
        link = tcp_client(running, 0)
        assert read_param(link, 1, PARAM_MASS_KG) > 0.0
        link.write(_ping_frame()[:7])  # leave half a frame behind
        link.close()
    link = tcp_client(running, 0)
    ack = command(link, 1, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    wait_for(link, "AUTOPILOT_VERSION")
    assert running.counters(0).bad_frames == 0
    link.close()
