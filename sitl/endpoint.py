"""MAVLink in and out for one simulated vehicle: decode, dispatch by message type, encode.

Incoming bytes are decoded with pymavlink's ``parse_buffer`` on whole chunks, one parser per peer
(:mod:`sitl.transport` says which peer sent them); a chunk that is only whole setpoint frames
(the lockstep case) takes :func:`protocols.mavlink_framing.decode_whole_frame_values` instead, and
its handler gets the setpoint's field values (named as the message's attributes) rather than a
message object. Each message goes to the handler of its type in :attr:`VehicleEndpoint.handlers`.
Handlers talk to the vehicle only through the ``Fleet`` contract (ARCHITECTURE.md) and queue
replies as pymavlink message objects, which are framed into bytes at the network edge
(:meth:`VehicleEndpoint.send`, :mod:`protocols.mavlink_framing`).

Stream rates are kept per link (each TCP client, each UDP peer), as ArduPilot keeps them per
channel: REQUEST_DATA_STREAM and SET_MESSAGE_INTERVAL change what the link they came on receives,
never another's (one client's REQUEST_DATA_STREAM(stop) once silenced the GCS's own
LOCAL_POSITION_NED). :meth:`VehicleEndpoint.publish` frames each message due on any link once
and hands every link its own list.

MAVLink 1 is read-only: a MAVLink 1 frame may read (parameters, stream rates for its own link,
a HEARTBEAT) but its commands, setpoints and parameter sets are refused (a command with a
COMMAND_ACK DENIED saying so) and counted in ``refused_mavlink1``; our GCS and every current
tool speak MAVLink 2, and only MAVLink 2 can be signed.

Signing (``signing``, a :class:`~protocols.mavlink_signing.LinkSigning`; ``swarm-gcs sitl
--signing-key``): the vehicle signs every frame it sends (one link id for all its links, since a
telemetry frame is framed once for every link), and judges every frame it receives with a
:class:`~protocols.mavlink_signing.SigningGate` before anything handles it: a frame with a bad
signature or a stale timestamp is refused, and so is an unsigned one (MAVLink 1 included) unless
the vehicle accepts unsigned frames; refusals are counted in :attr:`VehicleEndpoint.signing_counters`
and logged (the first of each kind, then at 10, 100, ...). Whole setpoint chunks keep the fast
path, signed or not, each frame judged. Without a key a signed frame is taken as unsigned: the
vehicle cannot tell a genuine signature from garbage, and does not pretend to (ArduPilot without a
key does the same).

Nothing a peer sends can stop the simulator: bad frames, unknown messages, messages for another
system, malformed setpoints and unknown commands are dropped or refused, and counted in
:class:`~sitl.vehicle_context.EndpointCounters` (which tests read). Should handling one message
raise all the same (a bug), the message is dropped, the fault logged with its traceback and
counted in ``handler_faults``, and the vehicle (and every other) keeps serving; the integration
tests fail on any such fault.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Hashable, Iterable, Mapping
from typing import Any

from protocols import frames
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_framing import Framer, decode_whole_frame_values
from protocols.mavlink_profile import (
    AUTOPILOT_COMPONENT_ID,
    DEFAULT_MESSAGE_RATES_HZ,
    system_id_for_index,
)
from protocols.mavlink_signing import LinkSigning, Signer, SigningCounters, SigningGate, wall_timestamp
from sitl import messages
from sitl.commands import CommandHandler, CommandRequest
from sitl.fleet_adapter import FleetLike, outcome_result
from sitl.param_protocol import ParamProtocol
from sitl.streams import StreamSchedule
from sitl.vehicle_context import EndpointCounters
from sitl.wire import WireState

Handler = Callable[[Any], None]

_log = logging.getLogger(__name__)

# SET_ATTITUDE_TARGET type_mask bits (ATTITUDE_TARGET_TYPEMASK).
_IGNORE_BODY_RATES = 0b0000_0111
_IGNORE_THRUST = 1 << 6
_IGNORE_ATTITUDE = 1 << 7
_FAST_DECODED = frozenset({mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET})
_MAGIC_V1 = 0xFE
_READ_ONLY = frozenset({"HEARTBEAT", "REQUEST_DATA_STREAM", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ"})
"""What a MAVLink 1 frame may ask: nothing that changes the vehicle or another link."""
_COMMANDS = frozenset({"COMMAND_LONG", "COMMAND_INT"})


class VehicleEndpoint:
    """The MAVLink 2 face of vehicle ``index`` (system id ``index + 1``, component 1).

    Args:
        index: the vehicle's 0-based index in the fleet.
        fleet: the simulated fleet (the ARCHITECTURE.md ``Fleet`` contract).
        rates_hz: default stream rates by message name; the other messages of
            :data:`sitl.messages.TELEMETRY` stream only once a GCS sets an interval for them.
        signing: sign what the vehicle sends and judge what it receives (module docstring);
            None: unsigned, every frame accepted.
    """

    def __init__(
        self,
        index: int,
        fleet: FleetLike,
        rates_hz: Mapping[str, float] = DEFAULT_MESSAGE_RATES_HZ,
        signing: LinkSigning | None = None,
    ) -> None:
        self.index = index
        self.system_id = system_id_for_index(index)
        self.counters = EndpointCounters()
        self._rates_hz = {**rates_hz, **{name: 0.0 for name in messages.TELEMETRY if name not in rates_hz}}
        self._schedules: dict[Hashable | None, StreamSchedule] = {}
        self._announced: set[Hashable | None] = set()
        self._link: Hashable | None = None  # the peer whose message is being handled
        self.last_setpoint_time_boot_ms: int | None = None
        """The ``time_boot_ms`` echoed by the last accepted SET_ATTITUDE_TARGET (lockstep)."""
        self.failsafe_active = False
        """Set by a failsafe event, cleared by a setpoint or disarming; HEARTBEAT says CRITICAL."""
        self._fleet = fleet
        self._gate: SigningGate | None = None
        signer: Signer | None = None
        if signing is not None:
            self._gate = SigningGate(signing.key, accept_unsigned=signing.accept_unsigned, now=wall_timestamp)
            signer = Signer(signing.key, signing.link_id, wall_timestamp)
        self._framer = Framer(self.system_id, AUTOPILOT_COMPONENT_ID, signer)
        self._parsers: dict[Hashable, mavlink.MAVLink] = {}
        self._outgoing: list[bytes] = []
        self._wire: WireState | None = None
        self._commands = CommandHandler(self)
        self._params = ParamProtocol(self)
        self.handlers: dict[str, Handler] = {
            "HEARTBEAT": _ignore,
            "COMMAND_LONG": self.on_command_long,
            "COMMAND_INT": self.on_command_int,
            "SET_MODE": self.on_set_mode,
            "SET_ATTITUDE_TARGET": self.on_set_attitude_target,
            "REQUEST_DATA_STREAM": self.on_request_data_stream,
            "PARAM_REQUEST_LIST": self._params.on_request_list,
            "PARAM_REQUEST_READ": self._params.on_request_read,
            "PARAM_SET": self._params.on_set,
            "FILE_TRANSFER_PROTOCOL": self.on_file_transfer_protocol,
        }

    @property
    def fleet(self) -> FleetLike:
        """The fleet this endpoint serves."""
        return self._fleet

    @property
    def schedule(self) -> StreamSchedule:
        """The stream intervals of the link whose message is being handled (None's outside one)."""
        return self._schedule_of(self._link)

    def _schedule_of(self, link: Hashable | None) -> StreamSchedule:
        schedule = self._schedules.get(link)
        if schedule is None:
            start_us = self._wire.t_us if self._wire is not None else 0
            schedule = self._schedules[link] = StreamSchedule(self._rates_hz, start_us)
        return schedule

    @property
    def signing_counters(self) -> SigningCounters | None:
        """What the signing gate accepted and refused; None without a key."""
        return None if self._gate is None else self._gate.counters

    @property
    def wire(self) -> WireState | None:
        """The latest telemetry in wire units, or None before the first :meth:`publish`."""
        return self._wire

    # ---- network edge -------------------------------------------------------------------------

    def receive(self, peer: Hashable, data: bytes) -> None:
        """Decode a chunk received from ``peer`` and dispatch every complete message in it.

        A decoder fault (a bug, ours or pymavlink's) drops the rest of the chunk and the peer's
        parser, so its stream restarts clean; it is logged and counted, never raised.
        """
        self._link = peer
        try:
            self._receive(peer, data)
        except Exception:
            self.counters.handler_faults += 1
            self._parsers.pop(peer, None)
            _log.exception("vehicle %d: decoding a chunk from %s failed; dropped", self.system_id, peer)
        finally:
            self._link = None
        if self._gate is not None:
            for line in self._gate.refusals_to_report():
                _log.warning("vehicle %d: %s", self.system_id, line)

    def _receive(self, peer: Hashable, data: bytes) -> None:
        parser = self._parsers.get(peer)
        if parser is None or parser.buf_len() == 0:
            admit = None if self._gate is None else self._gate.admit
            decoded = decode_whole_frame_values(data, _FAST_DECODED, admit)
            if decoded is not None:
                for message_class, values in decoded:
                    self._deliver(message_class.msgname, values)
                return
        if parser is None:
            parser = mavlink.MAVLink(None, self.system_id, AUTOPILOT_COMPONENT_ID)
            parser.robust_parsing = True
            self._parsers[peer] = parser
        for message in parser.parse_buffer(data) or ():
            self._dispatch(message)

    def forget_peer(self, peer: Hashable) -> None:
        """Drop the parser and stream rates of a peer that went away (a reconnect starts clean)."""
        self._parsers.pop(peer, None)
        self._schedules.pop(peer, None)
        self._announced.discard(peer)

    def send(self, message: mavlink.MAVLink_message) -> None:
        """Encode ``message`` as this vehicle and queue it for the network."""
        self._outgoing.append(self._framer.frame(message))
        self.counters.sent += 1

    def take_outgoing(self) -> list[bytes]:
        """The packets queued since the last call, in order (the transport sends them)."""
        outgoing, self._outgoing = self._outgoing, []
        return outgoing

    # ---- telemetry ----------------------------------------------------------------------------

    def publish(self, wire: WireState, links: Iterable[Hashable] = ()) -> dict[Hashable, list[bytes]]:
        """The telemetry due at ``wire.t_us`` on each link, by its stream schedule.

        A link's first telemetry also carries GPS_GLOBAL_ORIGIN and HOME_POSITION, as ArduPilot
        sends them once its origin and home are set. A message due on several links is framed
        once (one sequence number), from its fields, without a pymavlink message object.

        Args:
            wire: this period's telemetry in wire units.
            links: the peers served now (``VehicleTransport.links``).

        Returns:
            Each link's packets, in order.
        """
        self._wire = wire
        framed: dict[str, bytes] = {}
        frame, i = self._framer.frame_fields, self.index
        streams: dict[Hashable, list[bytes]] = {}
        for link in links:
            due = self._schedule_of(link).due(wire.t_us)
            if link not in self._announced:
                self._announced.add(link)
                due += [name for name in messages.ANNOUNCED_AT_START if name not in due]
            packets = streams[link] = []
            for name in due:
                packet = framed.get(name)
                if packet is None:
                    packet = framed[name] = frame(*self._fields(name, wire, i))
                packets.append(packet)
        self.counters.sent += len(framed)
        return streams

    def build(self, name: str, wire: WireState, i: int) -> mavlink.MAVLink_message:
        """Build streamed message ``name`` for vehicle ``i`` (HEARTBEAT carries the failsafe flag)."""
        message_class, fields = self._fields(name, wire, i)
        return message_class(*fields)

    def _fields(self, name: str, wire: WireState, i: int) -> tuple[type, messages.Fields]:
        message_class, fields = messages.TELEMETRY[name]
        if name == "HEARTBEAT":
            return message_class, messages.heartbeat(wire, i, self.failsafe_active)
        return message_class, fields(wire, i)

    def announce(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (MAV_SEVERITY ``severity``) for the operator."""
        self.send(messages.statustext(severity, text))

    # ---- dispatch -----------------------------------------------------------------------------

    def _dispatch(self, message: mavlink.MAVLink_message) -> None:
        name = message.get_type()
        if name == "BAD_DATA":
            self.counters.bad_frames += 1
            return
        if isinstance(message, mavlink.MAVLink_unknown):
            self.counters.unknown_messages += 1
            return
        if self._gate is not None and not self._gate.admit(message.get_msgbuf()):
            return
        if name not in _READ_ONLY and message.get_msgbuf()[:1] == bytes((_MAGIC_V1,)):
            self._refuse_mavlink1(name, message)
            return
        self._deliver(name, message)

    def _refuse_mavlink1(self, name: str, message: mavlink.MAVLink_message) -> None:
        """A MAVLink 1 frame that would change something: counted; a command is answered DENIED."""
        self.counters.refused_mavlink1 += 1
        if name not in _COMMANDS or getattr(message, "target_system", 0) not in (0, self.system_id):
            return
        self.send(
            mavlink.MAVLink_command_ack_message(
                int(message.command),
                mavlink.MAV_RESULT_DENIED,
                0,
                0,
                message.get_srcSystem(),
                message.get_srcComponent(),
            )
        )
        self.announce(mavlink.MAV_SEVERITY_WARNING, "MAVLink 1 is read-only here: use MAVLink 2")

    def _deliver(self, name: str, message: Any) -> None:
        """Hand a well-formed message (an object, or field values by name) to its handler."""
        self.counters.messages += 1
        target = getattr(message, "target_system", 0)
        if target not in (0, self.system_id):
            self.counters.wrong_target += 1
            return
        handler = self.handlers.get(name)
        if handler is None:
            self.counters.unhandled += 1
            return
        try:
            handler(message)
        except Exception:
            self.counters.handler_faults += 1
            _log.exception("vehicle %d: handling %s failed; message dropped", self.system_id, name)

    def on_command_long(self, message: Any) -> None:
        """COMMAND_LONG: run the command and answer with COMMAND_ACK."""
        self._commands.run(
            CommandRequest.from_long(message), message.get_srcSystem(), message.get_srcComponent()
        )

    def on_command_int(self, message: Any) -> None:
        """COMMAND_INT: as COMMAND_LONG, with x/y/z in params 5–7."""
        self._commands.run(
            CommandRequest.from_int(message), message.get_srcSystem(), message.get_srcComponent()
        )

    def on_set_mode(self, message: Any) -> None:
        """SET_MODE: a custom (Copter) mode; answered with COMMAND_ACK for command 11, as ArduPilot."""
        self._commands.run(
            CommandRequest.from_set_mode(message), message.get_srcSystem(), message.get_srcComponent()
        )

    def on_set_attitude_target(self, message: Any) -> None:
        """SET_ATTITUDE_TARGET: NED quaternion and normalised thrust, as the paper's Euler angles.

        Honours type_mask: bit 7 ignores the attitude, bit 6 the thrust (the vehicle keeps the
        previous value), bits 0–2 the body rates. The onboard attitude loop takes setpoint
        derivatives as zero, so body rates may only be ignored or zero: a rate command is refused.
        A refused setpoint is counted and changes nothing, not even the lockstep echo. ``message``
        is a pymavlink message or, on the whole-frames path, its field values by the same names.
        """
        mask = int(message.type_mask)
        euler: tuple[float, float, float] | None = None
        thrust: float | None = None
        if not mask & _IGNORE_ATTITUDE:
            q = message.q
            if not frames.is_unit_quaternion(q):
                self.counters.rejected_setpoints += 1
                return
            # As floats end to end: one setpoint per vehicle per control period.
            euler = frames.euler_paper_from_quaternion_ned_floats(*q)
        if not mask & _IGNORE_THRUST:
            thrust = float(message.thrust)
            if not 0.0 <= thrust <= 1.0:  # also false for NaN
                self.counters.rejected_setpoints += 1
                return
        if (mask & _IGNORE_BODY_RATES) != _IGNORE_BODY_RATES:
            rates = (message.body_roll_rate, message.body_pitch_rate, message.body_yaw_rate)
            if not all(math.isfinite(rate) and rate == 0.0 for rate in rates):
                self.counters.rejected_setpoints += 1
                return
        result, _reason = outcome_result(self._fleet.set_attitude_target(self.index, euler, thrust))
        if result != mavlink.MAV_RESULT_ACCEPTED:
            self.counters.rejected_setpoints += 1
            return
        self.last_setpoint_time_boot_ms = int(message.time_boot_ms)
        self.failsafe_active = False

    def on_request_data_stream(self, message: Any) -> None:
        """REQUEST_DATA_STREAM: set (or stop) a group of streams, ArduPilot's grouping."""
        changed = self.schedule.set_stream_rate(
            int(message.req_stream_id), float(message.req_message_rate), bool(message.start_stop)
        )
        if not changed:
            self.counters.unhandled += 1

    def on_file_transfer_protocol(self, message: Any) -> None:
        """MAVFTP is not offered: NAK every request, so tools fall back to the parameter protocol."""
        payload = bytes(message.payload)
        seq = int.from_bytes(payload[0:2], "little")
        session, opcode = payload[2], payload[3]
        error = _FTP_FILE_NOT_FOUND if opcode == _FTP_OPEN_FILE_RO else _FTP_UNKNOWN_COMMAND
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2], reply[3], reply[4], reply[5] = session, _FTP_NAK, 1, opcode
        reply[12] = error
        self.send(
            mavlink.MAVLink_file_transfer_protocol_message(
                0, message.get_srcSystem(), message.get_srcComponent(), list(reply)
            )
        )


_FTP_OPEN_FILE_RO = 4
_FTP_NAK = 129
_FTP_UNKNOWN_COMMAND = 7
_FTP_FILE_NOT_FOUND = 10


def _ignore(_message: Any) -> None:
    """Messages that need no action (a GCS's HEARTBEAT)."""
