"""MAVLink commands of a simulated vehicle: COMMAND_LONG, COMMAND_INT and SET_MODE, each ACKed.

Every command gets exactly one COMMAND_ACK: ACCEPTED, or UNSUPPORTED for a command id we do not
implement, or DENIED/FAILED/TEMPORARILY_REJECTED with the reason also sent as a STATUSTEXT (the
ACK has no text field). The table :data:`CommandHandler.handlers` maps MAV_CMD ids to methods;
before a handler runs, its parameters are checked against :data:`sitl.command_params.COMMAND_PARAMS`
(which take NaN for "default", which must be numbers).

A reply never carries a received value the reply's field cannot hold: a message id or interval
is range-checked (and refused, naming the parameter) before it reaches MESSAGE_INTERVAL or the
stream schedule, so a well-formed command cannot make the framer's ``struct.pack`` fail.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import FORCE_ARM_MAGIC, CopterMode
from sitl import messages
from sitl.command_params import (
    COMMAND_PARAMS,
    MAX_MESSAGE_ID,
    SET_MODE_MESSAGE_ID,
    refusal,
    whole_number_in,
)
from sitl.fleet_adapter import FleetLike, outcome_result
from sitl.streams import DISABLED, MAX_INTERVAL_US
from sitl.vehicle_context import VehicleContext

Result = tuple[int, str]
"""A MAV_RESULT and, when refused, the reason for the operator."""

_ACCEPTED: Result = (mavlink.MAV_RESULT_ACCEPTED, "")
_MAX_REPORTED_MESSAGE_ID = 65_535  # MESSAGE_INTERVAL's message_id is a uint16


@dataclass(frozen=True)
class CommandRequest:
    """One command with COMMAND_LONG's seven float parameters (COMMAND_INT's x, y, z as 5–7)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]

    @classmethod
    def from_long(cls, message: Any) -> CommandRequest:
        """From a COMMAND_LONG."""
        m = message
        return cls(int(m.command), (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7))

    @classmethod
    def from_int(cls, message: Any) -> CommandRequest:
        """From a COMMAND_INT (x and y stay scaled integers; no command here uses them)."""
        m = message
        return cls(int(m.command), (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z))

    @classmethod
    def from_set_mode(cls, message: Any) -> CommandRequest:
        """From a SET_MODE message, as a DO_SET_MODE with its base and custom mode."""
        return cls(
            SET_MODE_MESSAGE_ID,
            (float(message.base_mode), float(message.custom_mode), 0.0, 0.0, 0.0, 0.0, 0.0),
        )


class CommandHandler:
    """Runs commands for one endpoint's vehicle and answers them.

    Args:
        endpoint: the vehicle's endpoint (its fleet, index, telemetry and send queue).
    """

    def __init__(self, endpoint: VehicleContext) -> None:
        self._endpoint = endpoint
        self.handlers: dict[int, Callable[[CommandRequest], Result]] = {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            mavlink.MAV_CMD_DO_SET_MODE: self._set_mode,
            SET_MODE_MESSAGE_ID: self._set_mode,
            mavlink.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            mavlink.MAV_CMD_NAV_LAND: self._land,
            mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._return_to_launch,
            mavlink.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_message_interval,
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._request_capabilities,
            mavlink.MAV_CMD_GET_HOME_POSITION: self._get_home_position,
        }
        self._replies: list[mavlink.MAVLink_message] = []

    def run(self, request: CommandRequest, source_system: int, source_component: int) -> None:
        """Run ``request`` and queue its COMMAND_ACK (then any message it asked for)."""
        endpoint = self._endpoint
        self._replies.clear()  # none left over from a handler that raised (the endpoint logs it)
        handler = self.handlers.get(request.command)
        if handler is None:
            result, reason = mavlink.MAV_RESULT_UNSUPPORTED, ""
        elif reason := refusal(COMMAND_PARAMS[request.command], request.params):
            result = mavlink.MAV_RESULT_DENIED
        else:
            result, reason = handler(request)
        if result == mavlink.MAV_RESULT_ACCEPTED:
            endpoint.counters.accepted_commands += 1
        else:
            endpoint.counters.rejected_commands += 1
            self._replies.clear()  # a refused command sends nothing but its ACK
        endpoint.send(
            mavlink.MAVLink_command_ack_message(
                request.command, result, 0, 0, source_system, source_component
            )
        )
        if reason:
            endpoint.announce(mavlink.MAV_SEVERITY_WARNING, reason)
        for reply in self._replies:
            endpoint.send(reply)

    def _vehicle(self) -> tuple[FleetLike, int]:
        return self._endpoint.fleet, self._endpoint.index

    def _arm_disarm(self, request: CommandRequest) -> Result:
        fleet, i = self._vehicle()
        arm, force = request.params[0], request.params[1]
        forced = math.isfinite(force) and round(force) == FORCE_ARM_MAGIC  # NaN force: not forced
        if arm == 1.0:
            return outcome_result(fleet.arm(i))
        if arm == 0.0:
            return outcome_result(fleet.disarm(i, force=forced))
        return mavlink.MAV_RESULT_DENIED, f"arm/disarm: param1 must be 0 or 1, got {arm:g}"

    def _set_mode(self, request: CommandRequest) -> Result:
        base_mode, custom_mode = request.params[0], request.params[1]
        if not round(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED, "set mode: only custom (Copter) modes are supported"
        try:
            mode = CopterMode(round(custom_mode))
        except ValueError:
            names = ", ".join(m.name for m in CopterMode)
            return mavlink.MAV_RESULT_DENIED, f"unknown mode {custom_mode:g}; have {names}"
        fleet, i = self._vehicle()
        return outcome_result(fleet.set_mode(i, mode))

    def _takeoff(self, request: CommandRequest) -> Result:
        altitude_m = request.params[6]
        if not altitude_m > 0.0:
            return mavlink.MAV_RESULT_DENIED, f"takeoff: altitude must be > 0 m, got {altitude_m:g}"
        fleet, i = self._vehicle()
        return outcome_result(fleet.takeoff(i, altitude_m))

    def _land(self, _request: CommandRequest) -> Result:
        fleet, i = self._vehicle()
        return outcome_result(fleet.land(i))

    def _return_to_launch(self, _request: CommandRequest) -> Result:
        fleet, i = self._vehicle()
        return outcome_result(fleet.set_mode(i, CopterMode.RTL))

    def _request_message(self, request: CommandRequest) -> Result:
        message_id = whole_number_in(request.params[0], 0, MAX_MESSAGE_ID)
        if message_id is None:
            return _out_of_range("request message", 1, request.params[0])
        if message_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._replies.append(messages.autopilot_version(self._endpoint.system_id))
            return _ACCEPTED
        name = messages.MESSAGE_NAMES_BY_ID.get(message_id)
        if name is None:
            return mavlink.MAV_RESULT_DENIED, f"request message: message {message_id} is not available"
        return self._reply_with(name, "request message")

    def _set_message_interval(self, request: CommandRequest) -> Result:
        message_id = whole_number_in(request.params[0], 0, MAX_MESSAGE_ID)
        if message_id is None:
            return _out_of_range("set interval", 1, request.params[0])
        name = messages.MESSAGE_NAMES_BY_ID.get(message_id)
        if name is None:
            return mavlink.MAV_RESULT_DENIED, f"set interval: message {message_id} is not streamed"
        interval_us = _interval_us(request.params[1])
        if interval_us is None:
            return _out_of_range("set interval", 2, request.params[1])
        self._endpoint.schedule.set_interval_us(name, interval_us)
        return _ACCEPTED

    def _get_message_interval(self, request: CommandRequest) -> Result:
        message_id = whole_number_in(request.params[0], 0, _MAX_REPORTED_MESSAGE_ID)
        if message_id is None:
            return _out_of_range("get interval", 1, request.params[0])
        name = messages.MESSAGE_NAMES_BY_ID.get(message_id)
        interval_us = self._endpoint.schedule.interval_us(name) if name is not None else 0
        self._replies.append(mavlink.MAVLink_message_interval_message(message_id, interval_us))
        return _ACCEPTED

    def _request_capabilities(self, _request: CommandRequest) -> Result:
        self._replies.append(messages.autopilot_version(self._endpoint.system_id))
        return _ACCEPTED

    def _get_home_position(self, _request: CommandRequest) -> Result:
        return self._reply_with("HOME_POSITION", "home position")

    def _reply_with(self, name: str, command: str) -> Result:
        """Queue streamed message ``name`` built from the latest telemetry (none before the first)."""
        wire = self._endpoint.wire
        if wire is None:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, f"{command}: no telemetry yet"
        self._replies.append(self._endpoint.build(name, wire, self._endpoint.index))
        return _ACCEPTED


def _interval_us(value: float) -> int | None:
    """SET_MESSAGE_INTERVAL's param2 as µs (−1 off, 0 default, else rounded, at least 1), or None.

    None for anything else: other negative values, NaN, infinities, and intervals above what
    MESSAGE_INTERVAL's int32 ``interval_us`` can report.
    """
    if value in (DISABLED, 0.0):
        return int(value)
    if 0.0 < value <= MAX_INTERVAL_US:
        return max(round(value), 1)
    return None


def _out_of_range(command: str, number: int, value: float) -> Result:
    """DENIED, naming the command and parameter (short: STATUSTEXT holds 50 characters)."""
    return mavlink.MAV_RESULT_DENIED, f"{command}: param{number} {value:g} out of range"
