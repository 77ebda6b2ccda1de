"""One MAVLink 2 connection to one vehicle, from any pymavlink connection string, and its reader.

The link only moves bytes: it opens the connection (``tcp:host:port``, ``udpin:``, ``udpout:``,
a serial device), reads whatever has arrived in one system call, frames it, and hands every valid
frame to the telemetry sink (the tlog writer) before returning it. It does no per-message
bookkeeping of its own (pymavlink's ``post_message`` state tracking is skipped on purpose: the
router keeps the state the GCS needs). Outgoing messages are plain pymavlink message objects,
packed here, at the network edge.

Framing and decoding: a vehicle streams five messages every control period and the GCS reads two
of them, so decoding every frame into a pymavlink object (about 8 µs each) cost more than the rest
of a control step. :meth:`VehicleLink.read` therefore frames the stream itself and checks each
MAVLink 2 frame's CRC (``protocols.mavlink_frames.checksum_ok``, with the message's CRC_EXTRA);
only the message ids the caller asks for are decoded, into pymavlink's message objects, by the lean
decoder of :mod:`protocols.mavlink_framing` (a third of ``MAVLink.decode``'s cost), the others are
returned as :class:`RawFrame` (type, sender and the frame's bytes: all a log and the link-loss
clock need). MAVLink 1 frames, and frames the lean decoder cannot judge, are decoded by
pymavlink. Garbage, bad CRCs, unknown message ids and frames pymavlink refuses are counted in
:attr:`VehicleLink.bad_frames` and dropped.

Signing (``signing``, a :class:`~protocols.mavlink_signing.LinkSigning`): every frame sent is
signed by the lean framer with the link's id and a fresh timestamp, and every valid frame
received is judged by a :class:`~protocols.mavlink_signing.SigningGate` (after its CRC, before the
sink sees it): unsigned frames and MAVLink 1 are refused on a signed-only link, frames with a bad
signature or a stale timestamp always; refusals are counted in :attr:`VehicleLink.signing_counters`
and reported through ``say`` (the first of each kind, then at 10, 100, ...). Signed frames take
the same lean decoding as unsigned ones. The key is never given to pymavlink: its
``check_signature`` lets a forged frame move a stream's timestamp (protocols/mavlink_signing.py),
the gate moves it only for a good signature.
"""

from __future__ import annotations

import contextlib
import errno
import select
import socket
import struct
from collections.abc import Callable, Collection
from typing import Any

from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_frames import HEADER_V2, IFLAG_SIGNED, MAGIC_V1, MAGIC_V2, checksum_ok, frame_size
from protocols.mavlink_framing import Framer, decode_frame
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from protocols.mavlink_signing import (
    LinkSigning,
    Signer,
    SigningCounters,
    SigningGate,
    load_key,
    wall_timestamp,
)
from protocols.mission import Mission
from protocols.mission_models import Signing

_READ_CHUNK_BYTES = 65536
_MARKERS = (bytes([MAGIC_V2]), bytes([MAGIC_V1]))


class RawFrame:
    """A valid MAVLink frame that was not decoded: what a log and a router need of it.

    Its methods carry pymavlink's names: it answers the calls a tlog writer and a router make of a
    pymavlink message (``get_type``, ``get_msgId``, ``get_srcSystem``, ``get_srcComponent``,
    ``get_msgbuf``), so both take either.
    """

    __slots__ = ("_frame", "_msg_id", "_name", "_src_component", "_src_system")

    def __init__(self, frame: bytes, msg_id: int, name: str, src_system: int, src_component: int) -> None:
        self._frame = frame
        self._msg_id = msg_id
        self._name = name
        self._src_system = src_system
        self._src_component = src_component

    def get_type(self) -> str:
        """The message name, e.g. ``SERVO_OUTPUT_RAW``."""
        return self._name

    def get_msgId(self) -> int:
        """The MAVLink message id."""
        return self._msg_id

    def get_srcSystem(self) -> int:
        """The sender's system id."""
        return self._src_system

    def get_srcComponent(self) -> int:
        """The sender's component id."""
        return self._src_component

    def get_msgbuf(self) -> bytes:
        """The frame's bytes as received."""
        return self._frame


def mission_signing(mission: Mission, system_id: int) -> Signing | None:
    """The signing settings of vehicle ``system_id``'s link: its own, else the swarm's, else None."""
    vehicle = mission.vehicle(system_id)
    return vehicle.signing if vehicle.signing is not None else mission.autopilot.signing


def link_signing(mission: Mission, system_id: int) -> LinkSigning | None:
    """What :class:`VehicleLink` needs to sign vehicle ``system_id``'s link (the key loaded).

    Raises:
        UserError: the key file is missing, unreadable, open to others or not a key (naming it).
    """
    settings = mission_signing(mission, system_id)
    if settings is None:
        return None
    link_id = system_id if settings.link_id is None else settings.link_id
    return LinkSigning(load_key(settings.key_file), link_id, settings.accept_unsigned)


Received = mavlink.MAVLink_message | RawFrame
"""What :meth:`VehicleLink.read` returns: a decoded message, or a valid frame left undecoded."""

MessageSink = Callable[[Received], None]
"""Receives every valid frame read from the vehicle, in arrival order (e.g. a tlog writer)."""

SentSink = Callable[[bytes], None]
"""Receives the bytes of every frame written to the vehicle, in order (e.g. a tlog writer)."""


def _has_peer(connection: Any) -> bool:
    """Whether a connection knows whom to send to: a ``udpin`` one only once a datagram came
    (pymavlink's ``clients``, ``last_address`` in its older releases); every other kind always."""
    if not getattr(connection, "udp_server", False):
        return True
    return bool(getattr(connection, "clients", None) or getattr(connection, "last_address", None))


class LinkClosedError(ConnectionError):
    """The peer closed the connection (TCP end of stream or reset)."""


class VehicleLink:
    """A MAVLink 2 connection to one vehicle.

    Args:
        connection: a pymavlink connection string (``tcp:127.0.0.1:5760``, ``udpin:0.0.0.0:14550``,
            ``udpout:127.0.0.1:14540``, ``/dev/ttyUSB0``...).
        name: how errors name the vehicle, e.g. ``"vehicle 2"``.
        source_system: our MAVLink system id (a GCS is 255 by convention).
        source_component: our MAVLink component id.
        sink: called with every valid message received, before it is returned by :meth:`read`.
        sent: called with every frame the connection took, as written (signed on a signed link).
        baud: serial baud rate (ignored for sockets).
        signing: sign what we send and judge what we receive (module docstring); None: unsigned.
        say: where signing refusals are reported (a line each; None: nowhere).

    Raises:
        UserError: when the connection cannot be opened (nobody listening, bad device), naming
            the vehicle and the connection string.
    """

    def __init__(
        self,
        connection: str,
        *,
        name: str,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
        sink: MessageSink | None = None,
        sent: SentSink | None = None,
        baud: int = 115200,
        signing: LinkSigning | None = None,
        say: Callable[[str], None] | None = None,
    ) -> None:
        self.connection = connection
        self.name = name
        self._sink = sink
        self._sent = sent
        self._ids = (source_system, source_component, baud)
        self._say = say
        self._gate: SigningGate | None = None
        self._signer: Signer | None = None
        if signing is not None:
            now = wall_timestamp
            self._gate = SigningGate(signing.key, accept_unsigned=signing.accept_unsigned, now=now)
            self._signer = Signer(signing.key, signing.link_id, now)
        self._open()
        self.bad_frames = 0
        self.messages_received = 0
        self.closed = False

    def _open(self) -> None:
        source_system, source_component, baud = self._ids
        connection, name = self.connection, self.name
        try:
            self._conn = mavutil.mavlink_connection(
                connection,
                baud=baud,
                source_system=source_system,
                source_component=source_component,
                retries=0,
                autoreconnect=False,
            )
        except (OSError, ValueError) as error:
            raise UserError(f"{name}: cannot open MAVLink connection {connection!r}: {error}.") from None
        self._conn.mav.robust_parsing = True
        self._framer = Framer(source_system, source_component, self._signer)
        self._pending = bytearray()  # received bytes not yet framed (a frame split across reads)
        self._socket: socket.socket | None = getattr(self._conn, "port", None)
        if not isinstance(self._socket, socket.socket):
            self._socket = None
        self._tcp = self._socket is not None and self._socket.type == socket.SOCK_STREAM
        self._receive_timeout_s = -1.0  # the socket's SO_RCVTIMEO (TCP), -1 before the first wait
        if self._tcp:
            # Blocking mode with a kernel receive timeout: a wait for telemetry is one recv system
            # call (one release of the GIL) instead of select then recv; sends stay non-blocking
            # (MSG_DONTWAIT), as pymavlink's were.
            assert self._socket is not None
            self._socket.setblocking(True)

    def reopen(self) -> None:
        """Open the connection again after the vehicle closed it (a new socket: a new file descriptor).

        ArduPilot's SITL closes its SERIAL0 TCP port once during start-up and listens again; any
        GCS that talks to a booting autopilot over TCP must connect again then.

        Raises:
            UserError: it cannot be opened (nobody listening yet).
        """
        with contextlib.suppress(OSError):
            self._conn.close()
        self._open()
        self.closed = False

    @property
    def tcp(self) -> bool:
        """True for a TCP connection (the one kind a vehicle can close and we can open again)."""
        return self._tcp

    @property
    def mav(self) -> mavlink.MAVLink:
        """The pymavlink encoder/decoder (our system and component ids, MAVLink 2, never a key)."""
        return self._conn.mav

    @property
    def signing_counters(self) -> SigningCounters | None:
        """What the signing gate accepted and refused; None on an unsigned link."""
        return None if self._gate is None else self._gate.counters

    def fileno(self) -> int:
        """The file descriptor to wait on (selectors, ``select``)."""
        return self._conn.fd

    def set_sink(self, sink: MessageSink | None) -> None:
        """Replace the telemetry sink (e.g. once the output directory is known)."""
        self._sink = sink

    def send(self, message: mavlink.MAVLink_message) -> None:
        """Frame ``message`` with our ids and the next sequence number and write it to the vehicle.

        Frames come from the lean framer (:mod:`protocols.mavlink_framing`, the bytes pymavlink's
        ``pack`` gives, a third of the cost), signed on a signed link. Like pymavlink's writers it
        never blocks: a message the connection cannot take now, or that a closed connection
        refuses, is dropped (the reader reports a closed connection), and not given to ``sent``; a
        ``udpin`` link before its first datagram has nobody to send to, and frames nothing.
        """
        if not self._tcp and not _has_peer(self._conn):
            return  # no frame, so no sequence number taken and nothing logged
        data = self._framer.frame(message)
        if not self._tcp:
            self._conn.write(data)
        else:
            assert self._socket is not None
            try:
                self._socket.send(data, socket.MSG_DONTWAIT)
            except OSError:
                return
        if self._sent is not None:
            self._sent(data)

    def wait_readable(self, timeout_s: float) -> bool:
        """Block up to ``timeout_s`` seconds for incoming bytes; True when some are waiting."""
        if self.closed:
            return False
        try:
            readable, _, _ = select.select([self._conn.fd], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            return False
        return bool(readable)

    def read(self, decode: Collection[int] | None = None, timeout_s: float = 0.0) -> list[Received]:
        """Read what has arrived and return the valid frames in it, in order.

        Args:
            decode: message ids to decode into pymavlink messages; the other valid frames come back
                as :class:`RawFrame`. None decodes every message.
            timeout_s: wait up to this long for bytes when none are waiting (0: do not wait).

        Corrupt frames (garbage, bad CRC, unknown id, refused signature) are counted in
        :attr:`bad_frames` and dropped; a frame split across reads is completed by the next one.

        Raises:
            LinkClosedError: when the peer closed a TCP connection.
        """
        data = self._recv_chunk(timeout_s)
        if not data:
            return []
        self._pending += data
        messages = self._frames(decode)
        self.messages_received += len(messages)
        if self._sink is not None:
            for message in messages:
                self._sink(message)
        return messages

    def _frames(self, decode: Collection[int] | None) -> list[Received]:
        """Take every complete frame out of the pending bytes (see the module docstring)."""
        buf = self._pending
        gate = self._gate
        refused = 0
        messages: list[Received] = []
        i, end = 0, len(buf)
        while i < end:
            magic = buf[i]
            if magic not in (MAGIC_V2, MAGIC_V1):  # garbage up to the next start marker
                starts = [k for k in (buf.find(m, i) for m in _MARKERS) if k >= 0]
                i = min(starts) if starts else end
                self.bad_frames += 1
                continue
            if magic == MAGIC_V1:
                if end - i < 2:
                    break
                size = frame_size(MAGIC_V1, buf[i + 1])
                if end - i < size:
                    break
                message = self._decoded(bytes(buf[i : i + size]))
            else:
                if end - i < HEADER_V2:
                    break
                incompat = buf[i + 2]
                size = frame_size(MAGIC_V2, buf[i + 1], incompat)
                if end - i < size:
                    break
                frame = bytes(buf[i : i + size])
                msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
                if incompat & ~IFLAG_SIGNED:  # a flag this MAVLink version does not define
                    message = None
                elif decode is None or msg_id in decode:
                    # The lean decoder takes the frames it can judge; pymavlink judges the rest.
                    message = decode_frame(frame) or self._decoded(frame)
                else:
                    message = self._checked(frame, msg_id)
            if message is None:
                self.bad_frames += 1  # and skip it whole, as pymavlink and the C library do
            elif gate is None or gate.admit(message.get_msgbuf()):
                messages.append(message)
            else:
                refused += 1
            i += size
        del buf[:i]
        if refused:
            self._report_refusals()
        return messages

    def _report_refusals(self) -> None:
        """Say what the signing gate refused (the first of each kind, then at 10, 100, ...)."""
        assert self._gate is not None
        for line in self._gate.refusals_to_report():
            if self._say is not None:
                self._say(f"{self.name}: {line}")

    def _decoded(self, frame: bytes) -> mavlink.MAVLink_message | None:
        """The frame decoded (CRC, signature and all) by pymavlink, or None when it refuses it."""
        try:
            message = self._conn.mav.decode(bytearray(frame))
        except mavlink.MAVError:
            return None
        return message if message.get_msgId() >= 0 else None  # UNKNOWN: an id not in the dialect

    @staticmethod
    def _checked(frame: bytes, msg_id: int) -> RawFrame | None:
        """A MAVLink 2 frame whose CRC checks out, left undecoded; None when it does not."""
        msg_type = mavlink.mavlink_map.get(msg_id)
        if msg_type is None or not checksum_ok(frame, msg_type.crc_extra):
            return None
        return RawFrame(frame, msg_id, msg_type.msgname, frame[5], frame[6])

    def _recv_chunk(self, timeout_s: float) -> bytes:
        if self.closed:
            raise LinkClosedError(f"{self.name}: link {self.connection!r} is closed")
        if not self._tcp:
            if timeout_s > 0.0 and not self.wait_readable(timeout_s):
                return b""
            data = self._conn.recv(_READ_CHUNK_BYTES)
            return bytes(data) if data else b""
        # TCP: read the socket directly so that end of stream is an error we handle, rather than
        # pymavlink's printed message and silent reconnect attempts.
        assert self._socket is not None
        try:
            if timeout_s <= 0.0:
                data = self._socket.recv(_READ_CHUNK_BYTES, socket.MSG_DONTWAIT)
            else:
                self._set_receive_timeout(timeout_s)
                data = self._socket.recv(_READ_CHUNK_BYTES)
        except BlockingIOError:  # nothing waiting, or nothing arrived within the timeout
            return b""
        except OSError as error:
            if error.errno in (errno.ECONNRESET, errno.EPIPE, errno.ENOTCONN):
                raise LinkClosedError(f"{self.name}: connection {self.connection!r} reset") from None
            raise
        if not data:
            raise LinkClosedError(f"{self.name}: connection {self.connection!r} closed by the vehicle")
        return data

    def _set_receive_timeout(self, timeout_s: float) -> None:
        """Set SO_RCVTIMEO (at least 1 µs: zero would mean "wait forever") when it changes."""
        if timeout_s == self._receive_timeout_s:
            return
        assert self._socket is not None
        seconds, micros = divmod(max(round(timeout_s * 1e6), 1), 1_000_000)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, struct.pack("@ll", seconds, micros))
        self._receive_timeout_s = timeout_s

    def close(self) -> None:
        """Close the connection; safe to call more than once."""
        if self.closed:
            return
        self.closed = True
        with contextlib.suppress(OSError):
            self._conn.close()
