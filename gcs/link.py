"""One MAVLink 2 connection to one vehicle, from any pymavlink connection string, and its reader.

The link only moves bytes: it opens the connection (``tcp:host:port``, ``udpin:``, ``udpout:``,
a serial device), reads whatever has arrived in one system call, parses it with pymavlink's
``parse_buffer`` and hands every valid message to the telemetry sink (the tlog writer) before
returning it. It does no per-message bookkeeping of its own (pymavlink's ``post_message`` state
tracking is skipped on purpose: the router keeps the state the GCS needs), so the hot path costs
one ``recv`` and one parse per chunk. Outgoing messages are plain pymavlink message objects,
packed here, at the network edge.
"""

from __future__ import annotations

import contextlib
import errno
import select
import socket
from collections.abc import Callable

from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID

MessageSink = Callable[[mavlink.MAVLink_message], None]
"""Receives every valid message read from the vehicle, in arrival order (e.g. a tlog writer)."""

_READ_CHUNK_BYTES = 65536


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
        baud: serial baud rate (ignored for sockets).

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
        baud: int = 115200,
    ) -> None:
        self.connection = connection
        self.name = name
        self._sink = sink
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
        self._socket: socket.socket | None = getattr(self._conn, "port", None)
        if not isinstance(self._socket, socket.socket):
            self._socket = None
        self.bad_frames = 0
        self.messages_received = 0
        self.closed = False

    @property
    def mav(self) -> mavlink.MAVLink:
        """The pymavlink encoder/decoder (our system and component ids, MAVLink 2)."""
        return self._conn.mav

    def fileno(self) -> int:
        """The file descriptor to wait on (selectors, ``select``)."""
        return self._conn.fd

    def set_sink(self, sink: MessageSink | None) -> None:
        """Replace the telemetry sink (e.g. once the output directory is known)."""
        self._sink = sink

    def send(self, message: mavlink.MAVLink_message) -> None:
        """Pack ``message`` with our ids and sequence number and write it to the vehicle."""
        self._conn.write(message.pack(self._conn.mav))

    def wait_readable(self, timeout_s: float) -> bool:
        """Block up to ``timeout_s`` seconds for incoming bytes; True when some are waiting."""
        if self.closed:
            return False
        try:
            readable, _, _ = select.select([self._conn.fd], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            return False
        return bool(readable)

    def read(self) -> list[mavlink.MAVLink_message]:
        """Read what has arrived (non-blocking) and return the valid messages in it, in order.

        Corrupt frames (bad CRC, truncated) are counted in :attr:`bad_frames` and dropped.

        Raises:
            LinkClosedError: when the peer closed a TCP connection.
        """
        data = self._recv_chunk()
        if not data:
            return []
        parsed = self._conn.mav.parse_buffer(data)
        if not parsed:
            return []
        messages = []
        for message in parsed:
            if message.get_msgId() < 0:  # BAD_DATA / UNKNOWN placeholders from robust parsing
                self.bad_frames += 1
                continue
            messages.append(message)
        self.messages_received += len(messages)
        if self._sink is not None:
            for message in messages:
                self._sink(message)
        return messages

    def _recv_chunk(self) -> bytes:
        if self.closed:
            raise LinkClosedError(f"{self.name}: link {self.connection!r} is closed")
        if self._socket is None or self._socket.type != socket.SOCK_STREAM:
            data = self._conn.recv(_READ_CHUNK_BYTES)
            return bytes(data) if data else b""
        # TCP: read the socket directly so that end of stream is an error we handle, rather than
        # pymavlink's printed message and silent reconnect attempts.
        try:
            data = self._socket.recv(_READ_CHUNK_BYTES)
        except BlockingIOError:
            return b""
        except OSError as error:
            if error.errno in (errno.ECONNRESET, errno.EPIPE, errno.ENOTCONN):
                raise LinkClosedError(f"{self.name}: connection {self.connection!r} reset") from None
            raise
        if not data:
            raise LinkClosedError(f"{self.name}: connection {self.connection!r} closed by the vehicle")
        return data

    def close(self) -> None:
        """Close the connection; safe to call more than once."""
        if self.closed:
            return
        self.closed = True
        with contextlib.suppress(OSError):
            self._conn.close()
