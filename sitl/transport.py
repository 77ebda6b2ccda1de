"""Sockets for one simulated vehicle: a TCP server (any number of clients) and optional UDP.

Everything is non-blocking and driven by one shared :class:`selectors.BaseSelector`: the
simulator's step loop calls :func:`dispatch` on whatever the selector reports, so N vehicles need
no threads. Each registered key's ``data`` is a callable taking the event mask.

Bytes received are handed on per peer (``("tcp", n)`` or ``("udp", (host, port))``) so that
the endpoint can keep one MAVLink parser per peer: interleaving two clients' partial frames in one
parser would corrupt both. A client that disconnects is forgotten, and a new connection to the same
port gets a fresh link. A slow TCP client cannot stall the simulator: its backlog is capped and
the excess dropped (counted in :attr:`VehicleTransport.dropped_bytes`).
"""

from __future__ import annotations

import errno
import itertools
import selectors
import socket
from collections.abc import Callable, Hashable, Sequence

PeerId = Hashable
ReceiveHandler = Callable[[PeerId, bytes], None]
CloseHandler = Callable[[PeerId], None]

_RECV_SIZE = 65536
_MAX_TCP_BACKLOG_BYTES = 1 << 20
_MAX_DATAGRAM_BYTES = 8192
_LISTEN_BACKLOG = 4
_MAX_UDP_PEERS = 8  # the configured target plus clients that talk to us from elsewhere


def dispatch(selector: selectors.BaseSelector, timeout_s: float | None) -> None:
    """Wait up to ``timeout_s`` for socket events and run their handlers."""
    for key, mask in selector.select(timeout_s):
        key.data(mask)


class _TcpClient:
    """One accepted TCP connection and the bytes still waiting to go out."""

    def __init__(self, sock: socket.socket, peer: PeerId) -> None:
        self.sock = sock
        self.peer = peer
        self.backlog = bytearray()


class VehicleTransport:
    """The TCP server and optional UDP socket of one vehicle.

    Args:
        selector: the selector shared by every vehicle's sockets.
        tcp_address: ``(host, port)`` to listen on; port 0 picks a free port.
        udp_target: ``(host, port)`` to send UDP datagrams to, or None for no UDP.
        on_receive: called with ``(peer, data)`` for every chunk received.
        on_close: called with ``peer`` when a TCP client goes away.
    """

    def __init__(
        self,
        selector: selectors.BaseSelector,
        tcp_address: tuple[str, int],
        udp_target: tuple[str, int] | None,
        on_receive: ReceiveHandler,
        on_close: CloseHandler,
    ) -> None:
        self._selector = selector
        self._on_receive = on_receive
        self._on_close = on_close
        self._clients: dict[int, _TcpClient] = {}
        self._client_numbers = itertools.count()
        self.dropped_bytes = 0
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.setblocking(False)
        try:
            self._listener.bind(tcp_address)
        except OSError as error:
            self._listener.close()
            raise OSError(
                error.errno, f"cannot listen on TCP {tcp_address[0]}:{tcp_address[1]}: {error}"
            ) from error
        self._listener.listen(_LISTEN_BACKLOG)
        selector.register(self._listener, selectors.EVENT_READ, self._accept)
        self._udp: socket.socket | None = None
        self._udp_targets: list[tuple[str, int]] = []
        if udp_target is not None:
            self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._udp.setblocking(False)
            self._udp.bind((tcp_address[0], 0))
            self._udp_targets.append(udp_target)
            selector.register(self._udp, selectors.EVENT_READ, self._read_udp)

    @property
    def tcp_address(self) -> tuple[str, int]:
        """The ``(host, port)`` the TCP server listens on."""
        host, port = self._listener.getsockname()[:2]
        return host, port

    @property
    def udp_target(self) -> tuple[str, int] | None:
        """The ``(host, port)`` UDP datagrams are sent to, or None without UDP."""
        return self._udp_targets[0] if self._udp_targets else None

    @property
    def client_count(self) -> int:
        """How many TCP clients are connected now."""
        return len(self._clients)

    def send(self, packets: Sequence[bytes]) -> None:
        """Send encoded MAVLink packets to every TCP client and the UDP target(s)."""
        if not packets:
            return
        if self._clients:
            data = b"".join(packets)
            for client in list(self._clients.values()):
                self._send_tcp(client, data)
        if self._udp is not None:
            self._send_udp(packets)

    def close(self) -> None:
        """Close every socket of this vehicle."""
        for client in list(self._clients.values()):
            self._drop_client(client)
        for sock in (self._listener, self._udp):
            if sock is not None:
                self._selector.unregister(sock)
                sock.close()
        self._udp = None

    def _accept(self, _mask: int) -> None:
        try:
            sock, _ = self._listener.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client = _TcpClient(sock, ("tcp", next(self._client_numbers)))
        self._clients[sock.fileno()] = client
        self._selector.register(sock, selectors.EVENT_READ, lambda mask: self._service_tcp(client, mask))

    def _watch(self, client: _TcpClient, events: int) -> None:
        self._selector.modify(client.sock, events, lambda mask: self._service_tcp(client, mask))

    def _service_tcp(self, client: _TcpClient, mask: int) -> None:
        if mask & selectors.EVENT_WRITE:
            self._flush_tcp(client)
        if mask & selectors.EVENT_READ and client.sock.fileno() in self._clients:
            try:
                data = client.sock.recv(_RECV_SIZE)
            except BlockingIOError:
                return
            except OSError:
                data = b""
            if not data:
                self._drop_client(client)
                return
            self._on_receive(client.peer, data)

    def _send_tcp(self, client: _TcpClient, data: bytes) -> None:
        if client.backlog:
            if len(client.backlog) + len(data) > _MAX_TCP_BACKLOG_BYTES:
                self.dropped_bytes += len(data)
            else:
                client.backlog += data
            return
        try:
            sent = client.sock.send(data)
        except BlockingIOError:
            sent = 0
        except OSError:
            self._drop_client(client)
            return
        if sent < len(data):
            client.backlog += data[sent:]
            self._watch(client, selectors.EVENT_READ | selectors.EVENT_WRITE)

    def _flush_tcp(self, client: _TcpClient) -> None:
        try:
            sent = client.sock.send(client.backlog)
        except BlockingIOError:
            return
        except OSError:
            self._drop_client(client)
            return
        del client.backlog[:sent]
        if not client.backlog:
            self._selector.modify(
                client.sock, selectors.EVENT_READ, lambda mask: self._service_tcp(client, mask)
            )

    def _drop_client(self, client: _TcpClient) -> None:
        if self._clients.pop(client.sock.fileno(), None) is None:
            return
        self._selector.unregister(client.sock)
        client.sock.close()
        self._on_close(client.peer)

    def _read_udp(self, _mask: int) -> None:
        assert self._udp is not None
        while True:
            try:
                data, address = self._udp.recvfrom(_RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                # ICMP port-unreachable from an earlier datagram; nothing to read.
                return
            # A client talking to us from another port (``udpout:``) gets the stream as well.
            if address not in self._udp_targets and len(self._udp_targets) < _MAX_UDP_PEERS:
                self._udp_targets.append(address)
            self._on_receive(("udp", address), data)

    def _send_udp(self, packets: Sequence[bytes]) -> None:
        assert self._udp is not None
        datagrams: list[bytes] = []
        current: list[bytes] = []
        size = 0
        for packet in packets:
            if current and size + len(packet) > _MAX_DATAGRAM_BYTES:
                datagrams.append(b"".join(current))
                current, size = [], 0
            current.append(packet)
            size += len(packet)
        datagrams.append(b"".join(current))
        for target in self._udp_targets:
            for datagram in datagrams:
                try:
                    self._udp.sendto(datagram, target)
                except OSError as error:
                    if error.errno not in (errno.ECONNREFUSED, errno.EAGAIN, errno.ENOBUFS):
                        raise
                    self.dropped_bytes += len(datagram)
