"""Sockets for one simulated vehicle: a TCP server (any number of clients) and optional UDP.

Everything is non-blocking and driven by one shared :class:`selectors.BaseSelector`: the
simulator's step loop calls :func:`dispatch` on whatever the selector reports, so N vehicles need
no threads. Each registered key's ``data`` is a callable taking the event mask.

Bytes received are handed on per peer (``("tcp", n)`` or ``("udp", (host, port))``) so that
the endpoint can keep one MAVLink parser and one set of stream rates per peer (its *link*):
interleaving two clients' partial frames in one parser would corrupt both, and one client's
stream requests must not change what another receives. A client that disconnects is forgotten,
and a new connection to the same port gets a fresh link. A slow TCP client cannot stall the
simulator: its backlog is capped and the excess dropped (counted in
:attr:`VehicleTransport.dropped_bytes`).

What strangers can cost is bounded, since the simulator serves a shared lab network:

* at most :data:`MAX_TCP_CLIENTS` TCP clients per vehicle; one more is accepted and closed at once
  (counted in ``refused_connections``);
* when the process is out of file descriptors (``EMFILE``: 60 connections under a 64-descriptor
  limit stopped it), the vehicle stops accepting for :data:`ACCEPT_PAUSE_S` instead of failing, and
  every connected client is served on;
* at most :data:`MAX_UDP_PEERS` UDP peers besides the configured target, each forgotten (with its
  parser and stream rates) after :data:`UDP_PEER_TIMEOUT_S` of silence, so that peers that came
  and went do not lock new clients out; while every slot is held by a peer heard from recently,
  a new peer's datagrams are dropped (counted in ``refused_datagrams``). The target is kept.
"""

from __future__ import annotations

import errno
import itertools
import selectors
import socket
from collections.abc import Callable, Hashable, Mapping, Sequence

from sitl.clock import WallClock, monotonic_s

PeerId = Hashable
ReceiveHandler = Callable[[PeerId, bytes], None]
CloseHandler = Callable[[PeerId], None]

_RECV_SIZE = 65536
_MAX_TCP_BACKLOG_BYTES = 1 << 20
_MAX_DATAGRAM_BYTES = 8192
_LISTEN_BACKLOG = 4
MAX_TCP_CLIENTS = 8
"""TCP clients served at once per vehicle (ArduPilot's SITL serves one per serial port)."""
MAX_UDP_PEERS = 8
"""UDP peers served at once per vehicle besides the configured target."""
UDP_PEER_TIMEOUT_S = 10.0
"""Wall-clock silence after which a UDP peer is forgotten (GCSs send a HEARTBEAT every second)."""
ACCEPT_PAUSE_S = 1.0
"""How long a vehicle stops accepting connections when the process is out of descriptors."""
_OUT_OF_DESCRIPTORS = frozenset({errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM})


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
        on_close: called with ``peer`` when a TCP client goes away or a UDP peer is forgotten.
        clock_s: the wall clock (seconds) of UDP peer expiry and accept pauses.

    Attributes:
        dropped_bytes: bytes not sent to slow TCP clients or refused by the UDP stack.
        refused_connections: TCP connections closed at once (over :data:`MAX_TCP_CLIENTS`).
        accept_failures: connections that could not be accepted (out of descriptors).
        refused_datagrams: datagrams from UDP peers dropped while every slot was in use.
    """

    def __init__(
        self,
        selector: selectors.BaseSelector,
        tcp_address: tuple[str, int],
        udp_target: tuple[str, int] | None,
        on_receive: ReceiveHandler,
        on_close: CloseHandler,
        *,
        clock_s: WallClock = monotonic_s,
    ) -> None:
        self._selector = selector
        self._on_receive = on_receive
        self._on_close = on_close
        self._clock_s = clock_s
        self._clients: dict[int, _TcpClient] = {}
        self._client_numbers = itertools.count()
        self._accept_resume_s: float | None = None  # accepting paused until then
        self.dropped_bytes = 0
        self.refused_connections = 0
        self.accept_failures = 0
        self.refused_datagrams = 0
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
        self._udp_target = udp_target
        self._udp_peers: dict[tuple[str, int], float] = {}  # address -> last heard, wall s
        self._next_expiry_s = 0.0
        if udp_target is not None:
            self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._udp.setblocking(False)
            self._udp.bind((tcp_address[0], 0))
            selector.register(self._udp, selectors.EVENT_READ, self._read_udp)

    @property
    def tcp_address(self) -> tuple[str, int]:
        """The ``(host, port)`` the TCP server listens on."""
        host, port = self._listener.getsockname()[:2]
        return host, port

    @property
    def udp_target(self) -> tuple[str, int] | None:
        """The ``(host, port)`` UDP datagrams are sent to, or None without UDP."""
        return self._udp_target

    @property
    def client_count(self) -> int:
        """How many TCP clients are connected now."""
        return len(self._clients)

    @property
    def udp_peer_count(self) -> int:
        """How many UDP peers besides the configured target are served now."""
        return len(self._udp_peers)

    def links(self) -> list[PeerId]:
        """Every peer served now: the TCP clients, the UDP target and the UDP peers."""
        links: list[PeerId] = [client.peer for client in self._clients.values()]
        if self._udp_target is not None:
            links.append(("udp", self._udp_target))
        links += [("udp", address) for address in self._udp_peers]
        return links

    def send(self, packets: Sequence[bytes], streams: Mapping[PeerId, Sequence[bytes]] | None = None) -> None:
        """Send packets to every peer, and to each peer its own ``streams`` after them.

        Args:
            packets: encoded MAVLink packets for everyone (replies, STATUSTEXTs).
            streams: peer → the telemetry due on that peer's link (:meth:`links` names them).
        """
        streams = streams or {}
        if self._accept_resume_s is not None:
            self._resume_accepting()
        if self._clients:
            common = b"".join(packets)
            for client in list(self._clients.values()):
                own = streams.get(client.peer)
                data = common + b"".join(own) if own else common
                if data:
                    self._send_tcp(client, data)
        if self._udp is not None:
            self._send_udp(packets, streams)

    def close(self) -> None:
        """Close every socket of this vehicle."""
        for client in list(self._clients.values()):
            self._drop_client(client)
        for sock in (self._listener, self._udp):
            if sock is not None:
                if self._selector.get_map().get(sock.fileno()) is not None:  # not while accepting is paused
                    self._selector.unregister(sock)
                sock.close()
        self._udp = None

    def _accept(self, _mask: int) -> None:
        try:
            sock, _ = self._listener.accept()
        except BlockingIOError:
            return
        except OSError as error:
            if error.errno not in _OUT_OF_DESCRIPTORS:
                return  # the client gave up before we accepted it (ECONNABORTED ...)
            self.accept_failures += 1
            self._selector.unregister(self._listener)  # else the pending connection spins the loop
            self._accept_resume_s = self._clock_s() + ACCEPT_PAUSE_S
            return
        if len(self._clients) >= MAX_TCP_CLIENTS:
            self.refused_connections += 1
            sock.close()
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

    def _resume_accepting(self) -> None:
        if self._accept_resume_s is not None and self._clock_s() >= self._accept_resume_s:
            self._accept_resume_s = None
            self._selector.register(self._listener, selectors.EVENT_READ, self._accept)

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
            if address != self._udp_target and not self._admit_udp(address):
                self.refused_datagrams += 1
                continue
            self._on_receive(("udp", address), data)

    def _admit_udp(self, address: tuple[str, int]) -> bool:
        """Note that ``address`` was heard from now; False when there is no slot for it.

        A client talking to us from another port (``udpout:``) gets the streams as well.
        """
        now = self._clock_s()
        if address not in self._udp_peers and len(self._udp_peers) >= MAX_UDP_PEERS:
            self._expire_udp(now)
            if len(self._udp_peers) >= MAX_UDP_PEERS:
                return False
        self._udp_peers[address] = now
        return True

    def _expire_udp(self, now: float) -> None:
        """Forget the UDP peers silent for :data:`UDP_PEER_TIMEOUT_S` (their links go too)."""
        self._next_expiry_s = now + 1.0
        for address, heard in list(self._udp_peers.items()):
            if now - heard >= UDP_PEER_TIMEOUT_S:
                del self._udp_peers[address]
                self._on_close(("udp", address))

    def _send_udp(self, packets: Sequence[bytes], streams: Mapping[PeerId, Sequence[bytes]]) -> None:
        assert self._udp is not None
        if self._udp_peers and self._clock_s() >= self._next_expiry_s:
            self._expire_udp(self._clock_s())
        targets = [self._udp_target, *self._udp_peers] if self._udp_target else list(self._udp_peers)
        for target in targets:
            own = streams.get(("udp", target), ())
            for datagram in _datagrams([*packets, *own]):
                try:
                    self._udp.sendto(datagram, target)
                except OSError:  # refused, full, or an address a stranger's datagram came from
                    self.dropped_bytes += len(datagram)


def _datagrams(packets: Sequence[bytes]) -> list[bytes]:
    """Packets joined into datagrams of at most :data:`_MAX_DATAGRAM_BYTES` (none if no packets)."""
    datagrams: list[bytes] = []
    current: list[bytes] = []
    size = 0
    for packet in packets:
        if current and size + len(packet) > _MAX_DATAGRAM_BYTES:
            datagrams.append(b"".join(current))
            current, size = [], 0
        current.append(packet)
        size += len(packet)
    if current:
        datagrams.append(b"".join(current))
    return datagrams
