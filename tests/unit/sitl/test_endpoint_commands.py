"""Commands through one endpoint, no sockets: NaN where MAVLink allows it, refusals that name the
parameter and fit a STATUSTEXT, and no received value that can overflow a reply."""

from __future__ import annotations

import logging
import math
from typing import Any

import pytest

from protocols.frames import GeoPoint
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID, CopterMode
from sitl.command_params import COMMAND_PARAMS, SET_MODE_MESSAGE_ID, Use, refusal
from sitl.endpoint import VehicleEndpoint
from sitl.wire import homes_at, wire_state
from tests.unit.sitl.conftest import make_fleet

_NAN = math.nan
_STATUSTEXT_CHARS = 50
_HUGE = -1.2345678e30  # the longest "%g" a float gives: -1.23457e+30


def _endpoint() -> VehicleEndpoint:
    """Vehicle 1 of a fresh fleet, its first telemetry published (as the simulator starts it)."""
    fleet = make_fleet()
    endpoint = VehicleEndpoint(0, fleet)
    homes = homes_at(GeoPoint(47.0, 8.0, 400.0), fleet.start_pos_enu_m)
    endpoint.publish(wire_state(fleet.telemetry(), homes, fleet.get_param("VEH_OMEGA_MAX")))
    endpoint.take_outgoing()
    return endpoint


def _exchange(endpoint: VehicleEndpoint, message: mavlink.MAVLink_message) -> list[Any]:
    """Send ``message`` from a GCS; the endpoint's replies as pymavlink messages."""
    endpoint.receive("gcs", bytes(message.pack(mavlink.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID))))
    parser = mavlink.MAVLink(None)
    return list(parser.parse_buffer(b"".join(endpoint.take_outgoing())) or ())


def _command(endpoint: VehicleEndpoint, command_id: int, *params: float) -> tuple[Any, list[Any]]:
    """COMMAND_LONG ``command_id``; its COMMAND_ACK and the other replies."""
    values = [*params, *([0.0] * (7 - len(params)))]
    replies = _exchange(endpoint, mavlink.MAVLink_command_long_message(1, 1, command_id, 0, *values))
    (ack,) = [m for m in replies if m.get_type() == "COMMAND_ACK"]
    assert ack.command == command_id
    return ack, [m for m in replies if m.get_type() != "COMMAND_ACK"]


def _texts(replies: list[Any]) -> list[str]:
    return [m.text for m in replies if m.get_type() == "STATUSTEXT"]


def test_every_handled_command_declares_its_parameters() -> None:
    handled = set(_endpoint()._commands.handlers)
    assert handled == set(COMMAND_PARAMS)


def _bad_values() -> list[tuple[int, int, float]]:
    """(command, param number, value) for every parameter the SITL must refuse that value in."""
    cases = []
    for command_id, spec in COMMAND_PARAMS.items():
        if command_id == SET_MODE_MESSAGE_ID:  # a message of integers: it cannot carry NaN
            continue
        for number, param in enumerate(spec.params, start=1):
            if param.use is Use.REQUIRED:
                cases += [(command_id, number, value) for value in (_NAN, math.inf, -math.inf)]
            elif param.use is Use.OPTIONAL:
                cases += [(command_id, number, value) for value in (math.inf, -math.inf)]
    return cases


@pytest.mark.parametrize(("command_id", "number", "value"), _bad_values())
def test_a_non_number_is_denied_naming_the_parameter(command_id: int, number: int, value: float) -> None:
    endpoint = _endpoint()
    params = [0.0] * 7
    params[number - 1] = value
    ack, replies = _command(endpoint, command_id, *params)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    reason = refusal(COMMAND_PARAMS[command_id], params)
    assert len(reason) <= _STATUSTEXT_CHARS, reason
    assert _texts(replies) == [reason]
    assert f"param{number} " in reason


@pytest.mark.parametrize(
    ("name", "command_id", "params", "named"),
    [
        ("get interval of a 24-bit id", mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, (70_000,), "param1"),
        ("get interval of a negative id", mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, (-1,), "param1"),
        ("get interval of a huge id", mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, (_HUGE,), "param1"),
        ("get interval of a fraction", mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, (30.5,), "param1"),
        ("request beyond 24 bits", mavlink.MAV_CMD_REQUEST_MESSAGE, (2.0**24,), "param1"),
        ("request a huge id", mavlink.MAV_CMD_REQUEST_MESSAGE, (_HUGE,), "param1"),
        ("interval of a huge id", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (_HUGE, 1000), "param1"),
        ("interval above int32", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (30, 2.0**31), "param2"),
        ("interval -2", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (30, -2), "param2"),
        ("interval -0.5", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (30, -0.5), "param2"),
        ("interval huge", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (30, _HUGE), "param2"),
    ],
)
def test_an_out_of_range_id_or_interval_is_denied_and_changes_nothing(
    name: str, command_id: int, params: tuple[float, ...], named: str
) -> None:
    endpoint = _endpoint()
    before = dict(endpoint.schedule._interval_us)
    ack, replies = _command(endpoint, command_id, *params)
    assert ack.result == mavlink.MAV_RESULT_DENIED, name
    (text,) = _texts(replies)
    assert named in text and text.endswith("out of range"), text
    assert [m.get_type() for m in replies] == ["STATUSTEXT"]
    assert endpoint.schedule._interval_us == before
    assert endpoint.counters.handler_faults == 0


@pytest.mark.parametrize(
    ("interval_us", "reported_us"),
    [(-1, -1), (0, 20_000), (1, 1), (0.4, 1), (2**31 - 128, 2**31 - 128)],
)
def test_every_interval_a_message_interval_can_report_is_accepted(
    interval_us: float, reported_us: int
) -> None:
    endpoint = _endpoint()
    attitude = mavlink.MAVLINK_MSG_ID_ATTITUDE
    ack, _ = _command(endpoint, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, attitude, interval_us)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    _, replies = _command(endpoint, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, attitude)
    (interval,) = replies
    assert (interval.message_id, interval.interval_us) == (attitude, reported_us)


def test_mavsdk_style_takeoff_and_land_with_nan_in_every_optional_parameter() -> None:
    endpoint = _endpoint()
    fleet = endpoint.fleet
    assert fleet.set_mode(0, CopterMode.GUIDED).accepted
    assert fleet.arm(0).accepted
    ack, _ = _command(endpoint, mavlink.MAV_CMD_NAV_TAKEOFF, *([_NAN] * 6), 2.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    ack, _ = _command(endpoint, mavlink.MAV_CMD_NAV_LAND, *([_NAN] * 7))
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert fleet.telemetry().mode[0] == CopterMode.LAND


def test_nan_is_taken_as_default_where_mavlink_reserves_it() -> None:
    endpoint = _endpoint()
    # Arm with a NaN force (not forced), disarm; RTL, home and capabilities ignore their params.
    ack, _ = _command(endpoint, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, _NAN, _NAN)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    ack, _ = _command(endpoint, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, _NAN)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    for command_id in (mavlink.MAV_CMD_GET_HOME_POSITION, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
        ack, _ = _command(endpoint, command_id, *([_NAN] * 7))
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED, command_id
    ack, _ = _command(
        endpoint, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, _NAN
    )
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED


def test_a_handler_that_raises_is_logged_and_counted_and_the_endpoint_serves_on(
    caplog: pytest.LogCaptureFixture,
) -> None:
    endpoint = _endpoint()

    def broken(_message: Any) -> None:
        raise RuntimeError("a bug in a handler")

    endpoint.handlers["HEARTBEAT"] = broken
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    with caplog.at_level(logging.ERROR, logger="sitl.endpoint"):
        _exchange(endpoint, heartbeat)
    assert endpoint.counters.handler_faults == 1
    assert "vehicle 1: handling HEARTBEAT failed" in caplog.text
    assert "a bug in a handler" in caplog.text
    ack, _ = _command(endpoint, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
