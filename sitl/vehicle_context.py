"""What a vehicle's message handlers may use of its endpoint: a small Protocol and the counters.

The command and parameter handlers (:mod:`sitl.commands`, :mod:`sitl.param_protocol`) are handed
the endpoint typed as :class:`VehicleContext`, so they depend on this module and not on
:mod:`sitl.endpoint`, which builds them: the shell's modules import one another in one direction
only (endpoint → handlers → context).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from protocols.mavlink_dialect import mavlink
from sitl.fleet_adapter import FleetLike
from sitl.streams import StreamSchedule
from sitl.wire import WireState


@dataclass
class EndpointCounters:
    """What one vehicle's endpoint has received and refused; tests read these.

    Attributes:
        messages: well-formed messages decoded (any type, any target).
        bad_frames: frames pymavlink could not decode (bad CRC, prefix, length, flags).
        unknown_messages: well-formed frames with a message id outside the dialect.
        wrong_target: messages addressed to another system id (ignored).
        unhandled: known messages this vehicle does not act on (ignored).
        rejected_setpoints: SET_ATTITUDE_TARGETs refused (NaN, non-unit quaternion, thrust
            outside [0, 1], a rate command, or refused by the vehicle).
        accepted_commands: COMMAND_LONG/COMMAND_INT/SET_MODE answered ACCEPTED (the simulator
            rechecks who gates the lockstep clock when this changes).
        rejected_commands: COMMAND_LONG/COMMAND_INT/SET_MODE answered DENIED, FAILED,
            TEMPORARILY_REJECTED or UNSUPPORTED.
        rejected_params: PARAM_* requests for unknown names/indices or refused values.
        handler_faults: messages whose handling raised (a bug: logged with its traceback and
            the message dropped, so one packet cannot stop the simulator; tests assert none).
        refused_mavlink1: MAVLink 1 frames that would have changed something (MAVLink 1 is
            read-only).
        publish_faults: control periods whose telemetry could not be built or framed for this
            vehicle (a bug, or a state no field can hold: logged, the period's telemetry of this
            vehicle dropped, every other vehicle served).
        sent: messages queued for the network (a message sent on several links counts once).
    """

    messages: int = 0
    bad_frames: int = 0
    unknown_messages: int = 0
    wrong_target: int = 0
    unhandled: int = 0
    rejected_setpoints: int = 0
    accepted_commands: int = 0
    rejected_commands: int = 0
    rejected_params: int = 0
    handler_faults: int = 0
    refused_mavlink1: int = 0
    publish_faults: int = 0
    sent: int = 0


class VehicleContext(Protocol):
    """One vehicle's endpoint as its handlers see it (:class:`sitl.endpoint.VehicleEndpoint`)."""

    @property
    def index(self) -> int:
        """The vehicle's 0-based index in the fleet."""
        ...

    @property
    def system_id(self) -> int:
        """The vehicle's MAVLink system id."""
        ...

    @property
    def fleet(self) -> FleetLike:
        """The fleet the vehicle belongs to."""
        ...

    @property
    def counters(self) -> EndpointCounters:
        """The endpoint's counters (handlers count what they refuse)."""
        ...

    @property
    def schedule(self) -> StreamSchedule:
        """The stream intervals of the link the message being handled came on."""
        ...

    @property
    def wire(self) -> WireState | None:
        """The latest telemetry in wire units, or None before the first publish."""
        ...

    def send(self, message: mavlink.MAVLink_message) -> None:
        """Queue ``message`` for the network, sent as this vehicle."""
        ...

    def announce(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY ``severity``) for the operator."""
        ...

    def build(self, name: str, wire: WireState, i: int) -> mavlink.MAVLink_message:
        """Build streamed message ``name`` of vehicle ``i`` as a message object."""
        ...
