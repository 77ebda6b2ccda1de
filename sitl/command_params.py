"""Which of a command's seven parameters the SITL reads, and what NaN means in each.

MAVLink's MAV_CMD definition (common.xml) says "NaN and INT32_MAX may be used in float/integer
params to indicate optional/default values (e.g. to use the component's current yaw or latitude
rather than a specific value)". Ground stations rely on it: MAVSDK sends NaN in every parameter it
does not set (a takeoff is all NaN but the altitude), QGroundControl a NaN yaw for "keep the
current heading". So each handled command declares its parameters here, after common.xml:

* ``IGNORED``: Empty or Reserved in common.xml, or a field the SITL answers regardless of
  (ArduPilot does the same); anything is accepted, NaN and infinities included.
* ``OPTIONAL``: a value, or NaN for "default / current" (yaw, latitude, abort altitude ...);
  an infinity is no value of anything and is refused.
* ``REQUIRED``: the command means nothing without it (arm flag, mode, altitude, message id,
  interval); it must be a finite number, and the handler then checks its range.

A refusal is a MAV_RESULT_DENIED whose STATUSTEXT names the command and the parameter; the texts
stay within STATUSTEXT's 50 characters (the tests check).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

from protocols.mavlink_dialect import mavlink

SET_MODE_MESSAGE_ID = 11
"""ArduPilot ACKs the SET_MODE message as if it were a command with this number."""

MAX_MESSAGE_ID = 16_777_215
"""MAVLink 2 message ids are 24 bits (common.xml's maxValue for a message id parameter)."""


class Use(Enum):
    """How a command reads one parameter (see the module docstring)."""

    IGNORED = "ignored"
    OPTIONAL = "optional"
    REQUIRED = "required"


@dataclass(frozen=True)
class Param:
    """One parameter of a command: how it is read and a short label for refusals."""

    use: Use
    label: str = ""


_IGNORED = Param(Use.IGNORED)


def _optional(label: str) -> Param:
    return Param(Use.OPTIONAL, label)


def _required(label: str) -> Param:
    return Param(Use.REQUIRED, label)


@dataclass(frozen=True)
class CommandParams:
    """A command's short name (for STATUSTEXT) and its seven parameters, param1 first."""

    name: str
    params: tuple[Param, Param, Param, Param, Param, Param, Param]


def _command(name: str, *params: Param) -> CommandParams:
    padded = (*params, *([_IGNORED] * (7 - len(params))))
    return CommandParams(name, padded)  # type: ignore[arg-type]


COMMAND_PARAMS: dict[int, CommandParams] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: _command("arm", _required("arm"), _optional("force")),
    mavlink.MAV_CMD_DO_SET_MODE: _command("set mode", _required("base mode"), _required("custom mode")),
    SET_MODE_MESSAGE_ID: _command("set mode", _required("base mode"), _required("custom mode")),
    # The SITL takes off straight up, keeping its heading (as ArduCopter in GUIDED): pitch, flags,
    # yaw and position may be given or NaN, and are not acted on.
    mavlink.MAV_CMD_NAV_TAKEOFF: _command(
        "takeoff",
        _optional("pitch"),
        _IGNORED,
        _optional("flags"),
        _optional("yaw"),
        _optional("lat"),
        _optional("lon"),
        _required("altitude"),
    ),
    # The SITL lands where it is, keeping its heading: NaN yaw ("current heading mode") and NaN
    # position are what ground stations send.
    mavlink.MAV_CMD_NAV_LAND: _command(
        "land",
        _optional("abort alt"),
        _optional("land mode"),
        _IGNORED,
        _optional("yaw"),
        _optional("lat"),
        _optional("lon"),
        _optional("alt"),
    ),
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: _command("RTL"),
    # Request/interval params 2–6 are per-message extras none of our messages uses; param7
    # (response target) is ignored: replies go to every peer of the vehicle.
    mavlink.MAV_CMD_REQUEST_MESSAGE: _command("request message", _required("id")),
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: _command("set interval", _required("id"), _required("interval")),
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: _command("get interval", _required("id")),
    # param1 should be 1 ("send the version"); ArduPilot answers whatever it is, and so do we.
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _command("capabilities"),
    mavlink.MAV_CMD_GET_HOME_POSITION: _command("home position"),
}
"""The parameters of every command the SITL handles, by MAV_CMD id."""


def refusal(command: CommandParams, values: Sequence[float]) -> str:
    """Why ``values`` are not acceptable parameters of ``command``, or ``""`` when they are."""
    for number, (param, value) in enumerate(zip(command.params, values, strict=True), start=1):
        if param.use is Use.REQUIRED and not math.isfinite(value):
            return f"{command.name}: param{number} {param.label} must be a number"
        if param.use is Use.OPTIONAL and math.isinf(value):
            return f"{command.name}: param{number} {param.label} must be finite or NaN"
    return ""


def whole_number_in(value: float, low: int, high: int) -> int | None:
    """``value`` as an int when it is a whole number in ``[low, high]``, else None (NaN too)."""
    if math.isfinite(value) and float(value).is_integer() and low <= value <= high:
        return int(value)
    return None
