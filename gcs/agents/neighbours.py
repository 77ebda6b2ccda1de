"""The neighbour channel: how an agent exchanges state with its neighbours peer to peer over zenoh.

This is the only module that imports zenoh (its Python API changes between releases). One
:class:`NeighbourChannel` per agent opens its own zenoh session and

* publishes the agent's :class:`~protocols.codec.NeighbourState` every control step, with BLOCK
  congestion control (zenoh's default DROP loses samples under load, which would stall lockstep)
  and express (no batching delay);
* subscribes to the states of its neighbours only (one subscriber per neighbour, so a swarm of N
  agents with k neighbours each decodes N·k states a step, not N²), keeps the latest per vehicle
  (with its age by the injected clock) and, for lockstep, the recent states by step. It also
  subscribes, as soon as a formation epoch is received, to every vehicle that epoch links to this
  one, so a neighbour that is added at an epoch is already known at the step the epoch takes
  effect (zenoh declarations travel asynchronously: a subscription declared at the switch step
  could miss that very step). An observer (the supervisor: the GCS's own system id, or
  ``observe_swarm=True``) subscribes to the whole swarm instead;
* publishes and receives formation epochs;
* declares a liveliness token for its vehicle and turns the others' tokens into join and leave
  events. zenoh drops the token of a process whose TCP link closes at once (a killed process's
  sockets are closed by the kernel: measured about 4 ms after SIGKILL on loopback); a peer that
  vanishes without closing (a host or cable lost; a SIGSTOPped process in the tests) is noticed
  when the transport lease expires (zenoh's default is 10 s), so the lease is set to
  ``presence_timeout_s`` (measured: gone 1.00 s after SIGSTOP with 1 s, 0.50 s with 0.5 s; it
  rejoins by itself within milliseconds of SIGCONT). Every session of a swarm should use the
  same ``presence_timeout_s``: each side expires the other by the lease the other announced.

Mesh: in peer mode one agent (or the supervisor) listens on a well-known endpoint and the others
connect to it; zenoh's gossip then tells every peer of the others and they connect directly
(each peer listens on an ephemeral loopback port for that). Verified in the tests: two agents
that only know the first listener's endpoint appear in each other's direct peer list, and their
states still flow after the first listener is killed. A BLOCK publication to a frozen peer can
block until that peer's lease expires, never longer. Multicast scouting is off by default: sessions stay
private to the endpoints given. For agents on several machines, give listen endpoints on the
machine's address, or use client mode to a zenoh router.

Threads: zenoh-python runs a callback on a Python thread of its own per subscriber by default, so
every delivered state woke a thread and handed the GIL over (a 64-vehicle swarm in one process had
over 300 such threads, and a dozen context switches per vehicle per step). State callbacks are
therefore declared direct (``zenoh.handlers.Callback(..., indirect=False)``): they run on the thread
that delivers the sample, zenoh's receive thread, or in-process the publisher's own thread inside
``put``. That is safe because they never block: they decode, then hold one lock briefly to store
and notify (every reader takes the same lock), and no code holds that lock while it calls zenoh.
Measured: a 16-vehicle grid 2.1x -> 3.5x real time, 64 vehicles 0.44x -> 0.72x. Epoch and presence
callbacks (rare) keep zenoh's default. Malformed payloads are counted in
:attr:`NeighbourChannel.stats` and dropped.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Literal

import zenoh

from gcs.agents.zenoh_security import ChannelSecurity, security_settings, session_endpoints
from protocols import keys
from protocols.codec import (
    AgentReport,
    CodecError,
    FormationEpoch,
    NeighbourState,
    StandingPosition,
    decode_epoch,
    decode_land_request,
    decode_report,
    decode_stand,
    decode_state,
    encode_epoch,
    encode_land_request,
    encode_report,
    encode_stand,
    encode_state,
)
from protocols.errors import UserError
from protocols.mavlink_profile import GCS_SYSTEM_ID

_LOG = logging.getLogger(__name__)
_ENDPOINT_PROTOCOLS = ("tcp/", "udp/", "tls/", "quic/", "unixsock-stream/", "ws/")


@dataclass(frozen=True)
class ChannelConfig:
    """How a channel joins the zenoh network.

    Attributes:
        mode: ``"peer"`` (default; no router needed) or ``"client"`` (through a zenoh router
            given in ``connect``).
        listen: endpoints to listen on, e.g. ``["tcp/127.0.0.1:7447"]``. Empty in peer mode means
            an ephemeral port, so that peers told of this one by gossip can connect to it directly
            (on loopback unless secured and connecting to another host: see
            :func:`gcs.agents.zenoh_security.session_endpoints`).
        connect: endpoints of peers or routers to connect to.
        multicast_scouting: discover peers by UDP multicast on the network interfaces (off by
            default: tests and missions on one machine must not meet strangers).
        presence_timeout_s: the longest a vanished peer may still be reported present, seconds;
            it becomes zenoh's transport lease.
        step_history: how many recent steps of each vehicle are kept for :meth:`wait_for_step`.
        security: TLS, authentication and access control from the mission's secrets file
            (:mod:`gcs.agents.zenoh_security`); None: none, and listeners bound to loopback only.
    """

    mode: Literal["peer", "client"] = "peer"
    listen: Sequence[str] = ()
    connect: Sequence[str] = ()
    multicast_scouting: bool = False
    presence_timeout_s: float = 2.0
    step_history: int = 64
    security: ChannelSecurity | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("peer", "client"):
            raise UserError(f"The channel mode {self.mode!r} is neither 'peer' nor 'client'.")
        for name in ("listen", "connect"):
            endpoints = tuple(getattr(self, name))
            for endpoint in endpoints:
                if not isinstance(endpoint, str) or not endpoint.startswith(_ENDPOINT_PROTOCOLS):
                    raise UserError(
                        f"The channel {name} endpoint {endpoint!r} is not a zenoh endpoint "
                        "such as 'tcp/127.0.0.1:7447'."
                    )
            object.__setattr__(self, name, endpoints)
        if self.mode == "client" and not self.connect:
            raise UserError("The channel is in client mode but names no router to connect to.")
        if not self.presence_timeout_s > 0.0:
            raise UserError(f"The channel presence_timeout_s {self.presence_timeout_s} must be positive.")
        if not (isinstance(self.step_history, int) and self.step_history >= 1):
            raise UserError(f"The channel step_history {self.step_history!r} must be a positive integer.")


class PresenceKind(Enum):
    """Whether a vehicle's agent appeared or disappeared."""

    JOINED = "joined"
    LEFT = "left"


@dataclass(frozen=True)
class PresenceEvent:
    """A vehicle's agent joined or left, at ``at_s`` by the channel's clock."""

    sysid: int
    kind: PresenceKind
    at_s: float


@dataclass(frozen=True)
class ChannelStats:
    """Counters of one channel, a snapshot.

    Attributes:
        published: states this channel published.
        received: valid states received from other vehicles.
        epochs_received: valid formation epochs received (own ones included).
        malformed: payloads dropped because they did not decode or did not match their key.
        last_error: the reason the last malformed payload was dropped.
    """

    published: int = 0
    received: int = 0
    epochs_received: int = 0
    malformed: int = 0
    last_error: str = ""


class StepTimeoutError(TimeoutError):
    """:meth:`NeighbourChannel.wait_for_step` gave up: some neighbours have not published the step.

    Attributes:
        t_us: the step waited for.
        missing: neighbours without a state for ``t_us``.
        gone: the missing neighbours whose agent has left (the wait ends as soon as one does).
        received: the states that did arrive.
    """

    def __init__(
        self,
        t_us: int,
        missing: frozenset[int],
        gone: frozenset[int],
        received: dict[int, NeighbourState],
    ) -> None:
        reason = f"left: {sorted(gone)}" if gone else "timed out"
        super().__init__(f"step t_us={t_us}: no state from vehicles {sorted(missing)} ({reason})")
        self.t_us = t_us
        self.missing = missing
        self.gone = gone
        self.received = received


@dataclass
class _Store:
    """Everything the zenoh callbacks write, guarded by the channel's lock."""

    latest: dict[int, tuple[NeighbourState, float]] = field(default_factory=dict)
    by_step: dict[int, OrderedDict[int, NeighbourState]] = field(default_factory=dict)
    epochs: dict[int, FormationEpoch] = field(default_factory=dict)
    stands: dict[int, StandingPosition] = field(default_factory=dict)
    alive: set[int] = field(default_factory=set)
    gone: set[int] = field(default_factory=set)
    events: list[PresenceEvent] = field(default_factory=list)
    published: int = 0
    received: int = 0
    epochs_received: int = 0
    malformed: int = 0
    last_error: str = ""


class _SessionPool:
    """The zenoh sessions of this process, shared and ref-counted.

    Agents that run as threads of one process (the supervisor's default) would otherwise open a
    session each, and zenoh's peer mesh links every session to every other: 64 agents made 2,080
    TCP links, over 600 threads and 1.5 GB, and did not get through preflight in a minute. Channels
    with equal configurations share one session instead (their subscriptions, publishers and
    liveliness tokens stay their own; zenoh delivers between them in-process), so the mesh has one
    node per process. A configuration with a fixed listen endpoint could not be opened twice
    anyway.

    A configuration that would only connect to a session of this very process (the threaded
    agents, told to connect to the supervisor's listen endpoint) joins that session too, rather
    than reaching it through a loopback TCP link: every state then reaches the supervisor's
    observer in-process (measured: a state delivered over the link cost about 25 µs of CPU, zenoh's
    transmit and receive threads included, against about 5 µs in-process).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._sessions: dict[ChannelConfig, tuple[zenoh.Session, int]] = {}
        self._host: dict[ChannelConfig, ChannelConfig] = {}  # a joining config -> the session's own

    def acquire(self, config: ChannelConfig) -> zenoh.Session:
        """The session for ``config``: an open one it shares or joins, else one opened now.

        Raises:
            zenoh.ZError: zenoh could not open the session.
        """
        with self._lock:
            host = self._host.get(config) or next(
                (open_config for open_config in self._sessions if _joins(config, open_config)), config
            )
            session, users = self._sessions.get(host, (None, 0))
            if session is None:
                session = zenoh.open(_zenoh_config(config))
            self._sessions[host] = (session, users + 1)
            if host != config:
                self._host[config] = host
            return session

    def release(self, config: ChannelConfig) -> None:
        """Give back a session; the last user closes it (never raises, see ``NeighbourChannel.close``)."""
        with self._lock:
            host = self._host.get(config, config)
            session, users = self._sessions[host]
            if users > 1:
                self._sessions[host] = (session, users - 1)
                return
            del self._sessions[host]
            self._host = {joining: h for joining, h in self._host.items() if h != host}
        with contextlib.suppress(zenoh.ZError):
            session.close()


def _joins(config: ChannelConfig, open_config: ChannelConfig) -> bool:
    """True when ``config`` would only connect to the session opened for ``open_config``.

    That is: the same mode, scouting, lease and security, no listen endpoint of its own, and every
    endpoint it connects to is one that session listens on.
    """
    return (
        bool(config.connect)
        and not config.listen
        and config.mode == open_config.mode == "peer"
        and config.multicast_scouting == open_config.multicast_scouting
        and config.presence_timeout_s == open_config.presence_timeout_s
        and config.security == open_config.security
        and set(config.connect) <= set(open_config.listen)
    )


_POOL = _SessionPool()


def _zenoh_config(config: ChannelConfig) -> zenoh.Config:
    """Translate a :class:`ChannelConfig` to zenoh's JSON5 configuration.

    The endpoints and the security entries come from :mod:`gcs.agents.zenoh_security`: without
    security every listener is on loopback (and a warning is logged when the endpoints span
    hosts); with it, TLS, user/password authentication and the members-only access control.

    Raises:
        UserError: an endpoint cannot carry the configured security.
    """
    endpoints = session_endpoints(config.mode, config.listen, config.connect, config.security)
    if endpoints.warning:
        _LOG.warning(endpoints.warning)
    zconfig = zenoh.Config()
    zconfig.insert_json5("mode", json.dumps(config.mode))
    zconfig.insert_json5("scouting/multicast/enabled", json.dumps(config.multicast_scouting))
    zconfig.insert_json5("listen/endpoints", json.dumps(list(endpoints.listen)))
    zconfig.insert_json5("connect/endpoints", json.dumps(list(endpoints.connect)))
    zconfig.insert_json5(
        "transport/link/tx/lease", json.dumps(max(1, round(config.presence_timeout_s * 1000)))
    )
    for path, value in security_settings(config.security).items():
        zconfig.insert_json5(path, json.dumps(value))
    return zconfig


class NeighbourChannel:
    """One agent's view of its neighbours over zenoh (see the module docstring).

    Args:
        swarm: the swarm id (one zenoh key chunk).
        own_sysid: this agent's vehicle system id.
        neighbours: the system ids this agent listens to now (see :meth:`set_neighbours`).
        config: how to join the zenoh network.
        clock_s: seconds by which ages and presence events are measured (monotonic; inject a
            simulated clock in tests). It is called on zenoh's threads too, so it must be
            thread-safe.
        observe_swarm: receive every vehicle's state rather than only the neighbours' (a
            supervisor's view); None means "when ``own_sysid`` is the GCS's system id".

    Raises:
        UserError: bad ids, or zenoh could not open a session with the given endpoints.
    """

    def __init__(
        self,
        swarm: str,
        own_sysid: int,
        neighbours: Iterable[int],
        config: ChannelConfig | None = None,
        clock_s: Callable[[], float] = time.monotonic,
        *,
        observe_swarm: bool | None = None,
    ) -> None:
        self._swarm = keys.validate_swarm_id(swarm)
        self._own = keys.validate_sysid(own_sysid)
        self._config = config or ChannelConfig()
        self._clock_s = clock_s
        self._lock = threading.Lock()
        # Waits in progress: each its condition and how to wake it, called (once) by the notifier
        # when the condition has become true: the release of a lock a thread blocks on in
        # _wait_until, or notify_when_step's callback. A waiter thus wakes once per wait, when the
        # last state it needs arrives, not on every arrival (64 threaded agents woken k times a step
        # each spent their time in context switches).
        self._waiters: list[tuple[Callable[[], bool], Callable[[], None]]] = []
        self._store = _Store()
        self._neighbours = self._checked_neighbours(neighbours)
        self._closed = False
        self._seq = 0
        self._sysid_of_key: dict[str, int] = {}
        self._observe_swarm = own_sysid == GCS_SYSTEM_ID if observe_swarm is None else observe_swarm
        # Per-vehicle state subscribers (declared from the caller's thread only, under _declare).
        self._declare = threading.Lock()
        self._state_subs: dict[int, zenoh.Subscriber] = {}
        # Everything else declared on the (possibly shared) session, undeclared in reverse at close.
        self._declared: list[Any] = []
        self._epochs_watched = 0  # epochs whose linked vehicles have been subscribed to
        try:
            self._session = _POOL.acquire(self._config)
        except zenoh.ZError as error:
            raise UserError(
                f"The neighbour channel of vehicle {own_sysid} could not open a zenoh session "
                f"(listen {list(self._config.listen)}, connect {list(self._config.connect)}): {error}"
            ) from None
        try:
            # Subscribers before the liveliness token: a peer that sees our token can rely on our
            # subscriptions being declared to it already (declarations travel in order).
            if self._observe_swarm:
                self._declared.append(
                    self._session.declare_subscriber(keys.state_selector(swarm), _direct(self._on_state))
                )
            else:
                self.watch(self._neighbours)
            self._declared.append(self._session.declare_subscriber(keys.formation_key(swarm), self._on_epoch))
            self._declared.append(self._session.declare_subscriber(keys.stand_key(swarm), self._on_stand))
            self._declared.append(
                self._session.liveliness().declare_subscriber(
                    keys.liveliness_selector(swarm), self._on_presence, history=True
                )
            )
            self._state_pub = self._session.declare_publisher(
                keys.state_key(swarm, own_sysid),
                congestion_control=zenoh.CongestionControl.BLOCK,
                express=True,
            )
            self._declared.append(self._state_pub)
            self._epoch_pub = self._session.declare_publisher(
                keys.formation_key(swarm), congestion_control=zenoh.CongestionControl.BLOCK, express=True
            )
            self._declared.append(self._epoch_pub)
            self._stand_pub = self._session.declare_publisher(
                keys.stand_key(swarm), congestion_control=zenoh.CongestionControl.BLOCK
            )
            self._declared.append(self._stand_pub)
            self._declared.append(
                self._session.liveliness().declare_token(keys.liveliness_key(swarm, own_sysid))
            )
        except BaseException:
            self._undeclare()
            _POOL.release(self._config)
            raise

    # -- identity and topology ---------------------------------------------------------------

    @property
    def swarm(self) -> str:
        """The swarm id this channel belongs to."""
        return self._swarm

    @property
    def own_sysid(self) -> int:
        """This agent's vehicle system id."""
        return self._own

    @property
    def neighbours(self) -> frozenset[int]:
        """The system ids this agent listens to now."""
        with self._lock:
            return self._neighbours

    def _checked_neighbours(self, ids: Iterable[int]) -> frozenset[int]:
        result = frozenset(keys.validate_sysid(i) for i in ids)
        if self._own in result:
            raise UserError(f"Vehicle {self._own} is listed as its own neighbour.")
        return result

    def set_neighbours(self, ids: Iterable[int]) -> None:
        """Listen to ``ids`` from now on (at a formation epoch). States already received are kept.

        Vehicles not subscribed to yet are subscribed to now; subscriptions to former neighbours
        stay (a later epoch may bring them back, and a state a step costs little).
        """
        checked = self._checked_neighbours(ids)
        self.watch(checked)
        with self._lock:
            self._neighbours = checked
            waiters = self._take_waiters()
        _release(waiters)

    def watch(self, ids: Iterable[int]) -> None:
        """Subscribe to the states of ``ids`` ahead of making them neighbours (e.g. a coming epoch's).

        Declarations reach the publishers asynchronously, so subscribe at least a step before the
        states are needed; :meth:`set_neighbours` and received epochs do this by themselves.
        """
        if self._observe_swarm:
            return
        with self._declare:
            for sysid in sorted(frozenset(keys.validate_sysid(i) for i in ids) - {self._own}):
                if sysid not in self._state_subs and not self._closed:
                    self._state_subs[sysid] = self._session.declare_subscriber(
                        keys.state_key(self._swarm, sysid),
                        _direct(functools.partial(self._on_state_of, sysid)),
                    )

    def watch_announced(self) -> None:
        """Subscribe now to every vehicle that a received epoch links to this one (either way).

        Call it every step: an epoch is announced seconds before its switch, and a subscription
        declared only at the switch step misses the new neighbour's state of that step (it was
        published before the declaration reached the publisher), which stalled every switch that
        links vehicles that were not neighbours before. Cheap when no epoch is new.
        """
        if len(self._store.epochs) != self._epochs_watched:
            self._watch_epoch_links()

    def _watch_epoch_links(self) -> None:
        """Subscribe to every vehicle that a newly received epoch links to this one (either way)."""
        with self._lock:
            if len(self._store.epochs) == self._epochs_watched:
                return
            self._epochs_watched = len(self._store.epochs)
            linked = {
                j if i == self._own else i
                for epoch in self._store.epochs.values()
                for i, j in epoch.edges
                if self._own in (i, j)
            }
        self.watch(linked)

    @property
    def zid(self) -> str:
        """This session's zenoh id (for diagnostics)."""
        return str(self._session.zid())

    def peers(self) -> list[str]:
        """zenoh ids of the peers this session is directly connected to (for diagnostics)."""
        return [str(zid) for zid in self._session.info.peers_zid()]

    # -- state -----------------------------------------------------------------------------------

    def publish_state(self, state: NeighbourState) -> None:
        """Publish this agent's state for one step (blocks rather than drops under congestion)."""
        if state.sysid != self._own:
            raise ValueError(f"vehicle {self._own}'s channel cannot publish a state of vehicle {state.sysid}")
        self._state_pub.put(encode_state(state))
        with self._lock:
            self._store.published += 1

    def next_seq(self) -> int:
        """A fresh sequence number for the next published state (wraps at 2³²)."""
        with self._lock:
            seq = self._seq
            self._seq = (self._seq + 1) & 0xFFFF_FFFF
            return seq

    def latest(self, sysid: int) -> tuple[NeighbourState, float] | None:
        """The newest state received from ``sysid`` and its age in seconds by the channel's clock."""
        with self._lock:
            entry = self._store.latest.get(sysid)
        if entry is None:
            return None
        state, received_s = entry
        return state, self._clock_s() - received_s

    def wait_for_step(self, t_us: int, timeout_s: float) -> dict[int, NeighbourState]:
        """Block until every current neighbour has published its state of step ``t_us``.

        Wakes once, when the last missing state arrives (no polling). Ends early if a neighbour
        that is still missing has left the swarm. With ``timeout_s`` 0 it does not block: the
        answer of :meth:`notify_when_step`'s wake-up.

        Returns:
            The neighbours' states of step ``t_us``, by system id (empty without neighbours).

        Raises:
            StepTimeoutError: after ``timeout_s`` seconds, or when a missing neighbour left; it names
                the missing vehicles and carries the states that did arrive.
        """
        return self._step_states(t_us, timeout_s, exact=True)

    def wait_for_step_reached(self, t_us: int, timeout_s: float) -> dict[int, NeighbourState]:
        """Block until every current neighbour has published a state of step ``t_us`` or later.

        Unlike :meth:`wait_for_step` a neighbour that skipped the very step (on the ground the
        clock runs free until the vehicles arm) still counts, so this cannot deadlock on that.
        Wakes once, when the last neighbour behind catches up (no polling); ends early if a
        neighbour still behind has left.

        Returns:
            The newest state of each neighbour, by system id (empty without neighbours).

        Raises:
            StepTimeoutError: after ``timeout_s`` seconds, or when a neighbour still behind left; it
                names the vehicles behind and carries the newest states of the others.
        """
        return self._step_states(t_us, timeout_s, exact=False)

    def notify_when_step(self, t_us: int, wake: Callable[[], None], *, exact: bool = True) -> None:
        """Call ``wake()`` once, when :meth:`wait_for_step` (``exact``) or :meth:`wait_for_step_reached`
        of ``t_us`` would return or end early (a missing neighbour left).

        For a caller that waits on many things at once (:mod:`gcs.agents.step_driver`) instead of
        blocking a thread: it then asks with a timeout of 0. ``wake`` runs at once on this thread
        when the step is already complete, else later on the thread that completes it (zenoh's,
        or a publisher's of this process), outside the channel's lock; it must not block.
        """
        ready = self._step_ready(t_us, exact)
        with self._lock:
            if not ready():
                self._waiters.append((ready, wake))
                return
        wake()

    def _lacks(self, t_us: int, exact: bool) -> Callable[[int], bool]:
        """Whether a vehicle has no state of step ``t_us`` (``exact``), or none of it or later (lock held)."""
        if exact:
            by_step = self._store.by_step
            return lambda n: t_us not in by_step.get(n, ())
        latest = self._store.latest
        return lambda n: n not in latest or latest[n][0].t_us < t_us

    def _lacking(self, t_us: int, exact: bool) -> frozenset[int]:
        """Current neighbours without the state a wait for step ``t_us`` needs (lock held)."""
        lacks = self._lacks(t_us, exact)
        return frozenset(n for n in self._neighbours if lacks(n))

    def _step_ready(self, t_us: int, exact: bool) -> Callable[[], bool]:
        """The condition (lock held) that ends a wait for step ``t_us``: complete, or one missing left.

        It is evaluated at every state a waiting channel receives, so it builds nothing.
        """
        gone, lacks = self._store.gone, self._lacks(t_us, exact)

        def ready() -> bool:
            complete = True
            for n in self._neighbours:
                if lacks(n):
                    if n in gone:
                        return True
                    complete = False
            return complete

        return ready

    def _step_states(self, t_us: int, timeout_s: float, *, exact: bool) -> dict[int, NeighbourState]:
        self._wait_until(self._step_ready(t_us, exact), timeout_s)
        with self._lock:
            lacking = self._lacking(t_us, exact)
            if exact:
                received = {n: self._store.by_step[n][t_us] for n in self._neighbours - lacking}
            else:
                received = {n: self._store.latest[n][0] for n in self._neighbours - lacking}
            gone = lacking & self._store.gone
        if lacking:
            raise StepTimeoutError(t_us, lacking, frozenset(gone), received)
        return received

    def _on_state(self, sample: zenoh.Sample) -> None:
        """A state received by the observer's wildcard subscription: the key names the sender."""
        key = str(sample.key_expr)
        sysid = self._sysid_of_key.get(key)
        if sysid is None:
            sysid = keys.sysid_from_state_key(self._swarm, key)
            if sysid is not None:  # at most 255 valid keys, so the cache stays small
                self._sysid_of_key[key] = sysid
        if sysid != self._own:
            self._on_state_of(sysid, sample)

    def _on_state_of(self, sysid: int | None, sample: zenoh.Sample) -> None:
        """A state received from vehicle ``sysid`` (the subscription's key, so nothing to parse)."""
        try:
            state = _decoded_state(sample.payload.to_bytes())
            if sysid != state.sysid:
                raise CodecError(f"a state of vehicle {state.sysid} arrived on key {sample.key_expr}")
        except CodecError as error:
            self._count_malformed(f"{sample.key_expr}: {error}")
            return
        now_s = self._clock_s()
        with self._lock:
            self._store.latest[sysid] = (state, now_s)
            steps = self._store.by_step.get(sysid)
            if steps is None:
                steps = self._store.by_step[sysid] = OrderedDict()
            steps[state.t_us] = state
            if len(steps) > self._config.step_history:
                steps.popitem(last=False)
            self._store.received += 1
            waiters = self._take_waiters()
        _release(waiters)

    def _count_malformed(self, reason: str) -> None:
        with self._lock:
            self._store.malformed += 1
            self._store.last_error = reason

    # -- formation epochs ------------------------------------------------------------------------

    def publish_epoch(self, epoch: FormationEpoch) -> None:
        """Announce a formation epoch to every agent of the swarm (this one included)."""
        self._epoch_pub.put(encode_epoch(epoch))

    def latest_epoch(self) -> FormationEpoch | None:
        """The highest-numbered epoch received, whether or not its switch time has come."""
        self._watch_epoch_links()
        with self._lock:
            epochs = self._store.epochs
            return epochs[max(epochs)] if epochs else None

    def epoch(self, number: int) -> FormationEpoch | None:
        """Epoch ``number`` if it has been received (a later epoch does not hide it), else None."""
        self._watch_epoch_links()
        with self._lock:
            return self._store.epochs.get(number)

    def epoch_at(self, t_us: int) -> FormationEpoch | None:
        """The epoch in force at simulated time ``t_us``: the highest-numbered one already switched to."""
        self._watch_epoch_links()
        with self._lock:
            due = [e for e in self._store.epochs.values() if e.switch_t_us <= t_us]
        return max(due, key=lambda e: e.epoch) if due else None

    def wait_for_epoch(self, epoch: int, timeout_s: float) -> FormationEpoch | None:
        """Block until an epoch numbered ``epoch`` or higher is known; return it, or None at the timeout."""
        epochs = self._store.epochs
        self._wait_until(lambda: bool(epochs) and max(epochs) >= epoch, timeout_s)
        self._watch_epoch_links()
        with self._lock:
            newest = max(epochs, default=-1)
            return epochs[newest] if newest >= epoch else None

    def _on_epoch(self, sample: zenoh.Sample) -> None:
        try:
            epoch = decode_epoch(sample.payload.to_bytes())
        except CodecError as error:
            self._count_malformed(f"{sample.key_expr}: {error}")
            return
        with self._lock:
            # The first announcement of a number wins; a repeat does not rewrite history.
            self._store.epochs.setdefault(epoch.epoch, epoch)
            self._store.epochs_received += 1
            waiters = self._take_waiters()
        _release(waiters)

    # -- standing positions ----------------------------------------------------------------------

    def publish_stand(self, stand: StandingPosition) -> None:
        """Say where our vehicle stands (agents repeat it during preflight: late joiners hear it)."""
        self._stand_pub.put(encode_stand(stand))

    def stand_of(self, sysid: int) -> StandingPosition | None:
        """The newest standing position vehicle ``sysid``'s agent announced, or None."""
        with self._lock:
            return self._store.stands.get(sysid)

    def _on_stand(self, sample: zenoh.Sample) -> None:
        try:
            stand = decode_stand(sample.payload.to_bytes())
        except CodecError as error:
            self._count_malformed(f"{sample.key_expr}: {error}")
            return
        with self._lock:
            self._store.stands[stand.sysid] = stand

    # -- presence --------------------------------------------------------------------------------

    def alive(self) -> frozenset[int]:
        """System ids whose agents are present now (this one excluded)."""
        with self._lock:
            return frozenset(self._store.alive)

    def departed(self) -> frozenset[int]:
        """System ids whose agents were present and have left (and not come back)."""
        with self._lock:
            return frozenset(self._store.gone)

    def presence_events(self) -> list[PresenceEvent]:
        """Join and leave events since the previous call, oldest first."""
        with self._lock:
            events, self._store.events = self._store.events, []
        return events

    def wait_for_presence(self, ids: Iterable[int], timeout_s: float) -> frozenset[int]:
        """Block until the agents of ``ids`` are present; return those still absent at the timeout.

        Wait for this before the first :meth:`publish_state`: zenoh drops a publication for which
        it knows no subscriber yet, and a peer's token arrives after its subscriptions.
        """
        wanted, alive = frozenset(ids), self._store.alive
        self._wait_until(lambda: wanted <= alive, timeout_s)
        with self._lock:
            return wanted - alive

    def wait_until_gone(self, ids: Iterable[int], timeout_s: float) -> frozenset[int]:
        """Block until the agents of ``ids`` are absent; return those still present at the timeout."""
        wanted, alive = frozenset(ids), self._store.alive
        self._wait_until(lambda: wanted.isdisjoint(alive), timeout_s)
        with self._lock:
            return wanted & alive

    def _on_presence(self, sample: zenoh.Sample) -> None:
        sysid = keys.sysid_from_liveliness_key(self._swarm, str(sample.key_expr))
        if sysid is None or sysid == self._own:
            return
        joined = sample.kind == zenoh.SampleKind.PUT
        now_s = self._clock_s()
        with self._lock:
            if joined:
                self._store.alive.add(sysid)
                self._store.gone.discard(sysid)
            else:
                self._store.alive.discard(sysid)
                self._store.gone.add(sysid)
            kind = PresenceKind.JOINED if joined else PresenceKind.LEFT
            self._store.events.append(PresenceEvent(sysid, kind, now_s))
            waiters = self._take_waiters()
        _release(waiters)

    # -- waiting -----------------------------------------------------------------------------

    def _wait_until(self, ready: Callable[[], bool], timeout_s: float) -> None:
        """Block until ``ready()`` (called with the lock held) is true or ``timeout_s`` has passed.

        Every change to the store evaluates the waiting conditions (on the notifying thread, under
        the lock) and wakes the waiters whose condition now holds (no polling); callers read the
        outcome under the lock afterwards, so a timeout and a last-moment arrival give the same
        answer.
        """
        deadline = time.monotonic() + timeout_s
        with self._lock:
            if ready() or timeout_s <= 0.0:
                return
            blocker = threading.Lock()
            blocker.acquire()
            waiter = (ready, blocker.release)
            self._waiters.append(waiter)
        if not blocker.acquire(timeout=max(deadline - time.monotonic(), 0.0)):
            with self._lock:
                if waiter in self._waiters:
                    self._waiters.remove(waiter)

    def _take_waiters(self) -> list[Callable[[], None]]:
        """Unregister the waiters whose condition now holds (lock held); wake them after unlocking."""
        if not self._waiters:
            return []
        woken: list[Callable[[], None]] = []
        waiting: list[tuple[Callable[[], bool], Callable[[], None]]] = []
        for ready, wake in self._waiters:
            if ready():
                woken.append(wake)
            else:
                waiting.append((ready, wake))
        self._waiters = waiting
        return woken

    # -- statistics and shutdown -------------------------------------------------------------

    @property
    def stats(self) -> ChannelStats:
        """A snapshot of the channel's counters."""
        with self._lock:
            store = self._store
            return ChannelStats(
                store.published, store.received, store.epochs_received, store.malformed, store.last_error
            )

    def close(self) -> None:
        """Withdraw the liveliness token and the subscriptions, and give the session back.

        Safe to call more than once, and never raises: zenoh's close can time out when many
        sessions shut down at once on a loaded machine ("close operation timed out", seen with 64
        sessions in one process); the session is gone for this process either way, and its peers
        notice by the link or the lease.
        """
        with self._declare, self._lock:
            if self._closed:
                return
            self._closed = True
        self._undeclare()
        _POOL.release(self._config)

    def _undeclare(self) -> None:
        """Undeclare what this channel declared, token first (its peers see it leave at once)."""
        entities = list(reversed(self._declared)) + list(self._state_subs.values())
        self._declared, self._state_subs = [], {}
        for entity in entities:
            _undeclare_entity(entity)

    def __enter__(self) -> NeighbourChannel:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


_UNDECLARE_TRIES = 50
_UNDECLARE_RETRY_S = 0.01


def _undeclare_entity(entity: Any) -> None:
    """Undeclare one subscriber, publisher or token, never raising.

    zenoh-python's objects are PyO3 cells: an undeclare while another thread holds the same object
    (a sample being delivered to it, a put in progress) raises ``RuntimeError('Already borrowed')``.
    That borrow lasts microseconds, so the undeclare is tried again; it escaped ``close`` once and
    turned a pilot's switch to LOITER on an ArduPilot into "agent crashed". An entity still busy
    after the tries is left to the session (pooled: its peers see it go with the session's lease).
    """
    for _ in range(_UNDECLARE_TRIES):
        try:
            entity.undeclare()
            return
        except zenoh.ZError:
            return
        except RuntimeError as error:  # PyO3's borrow conflict
            last = error
            time.sleep(_UNDECLARE_RETRY_S)  # until the other thread lets go of it
    _LOG.warning("a zenoh entity could not be undeclared (%r); left to its session", last)


def _direct(callback: Callable[[zenoh.Sample], None]) -> zenoh.handlers.Callback:
    """``callback`` run on the thread that delivers the sample, not on a Python thread of its own.

    See "Threads" in the module docstring: only for callbacks that never block.
    """
    return zenoh.handlers.Callback(callback, indirect=False)


_DECODED_LIMIT = 4096
_decoded: dict[bytes, NeighbourState] = {}


def _decoded_state(payload: bytes) -> NeighbourState:
    """``decode_state``, once per payload in this process.

    Agents that run as threads share a session, so each state a vehicle publishes reaches every
    channel subscribed to it here (its k neighbours and the supervisor's observer): the first
    decodes it, the others find the same frozen state by its bytes (hashing 127 bytes costs a
    tenth of decoding them). Malformed payloads are not remembered: each receiver counts them. The
    table is emptied when full; dict reads and writes are atomic, so the callbacks need no lock.
    """
    state = _decoded.get(payload)
    if state is None:
        state = decode_state(payload)
        if len(_decoded) >= _DECODED_LIMIT:
            _decoded.clear()
        _decoded[payload] = state
    return state


def _release(waiters: list[Callable[[], None]]) -> None:
    """Wake ``waiters`` (outside the store lock, so that they find it free)."""
    for wake in waiters:
        wake()


class ReportChannel:
    """The closing words between agents and a supervisor that did not start them (``--agents external``).

    The supervisor cannot read such agents' stdout or signal their processes, so over the swarm's
    zenoh session (the same one as its observer's, or the agents' shared one: the pool joins it)
    each agent publishes its :class:`~protocols.codec.AgentReport` once when it ends
    (:func:`protocols.keys.report_key`), and the supervisor publishes a land request
    (:func:`protocols.keys.land_key`) when the swarm must land now. The supervisor's side also
    follows the agents' liveliness tokens (who appeared, who left), without a token of its own.

    Args:
        swarm: the swarm id.
        config: how to join the zenoh network (the channels' configuration).
        on_land: the agents' side: called with the reason of every land request received.
        supervise: the supervisor's side: receive reports and follow presence.

    Raises:
        UserError: zenoh could not open a session with the given endpoints.
    """

    def __init__(
        self,
        swarm: str,
        config: ChannelConfig,
        *,
        on_land: Callable[[str], None] | None = None,
        supervise: bool = False,
    ) -> None:
        self._swarm = keys.validate_swarm_id(swarm)
        self._config = config
        self._lock = threading.Lock()
        self._reports: dict[int, AgentReport] = {}
        self._appeared: set[int] = set()
        self._alive: set[int] = set()
        self._on_land = on_land
        self._declared: list[Any] = []
        self._closed = False
        try:
            self._session = _POOL.acquire(config)
        except zenoh.ZError as error:
            raise UserError(
                f"The report channel could not open a zenoh session (listen {list(config.listen)}, "
                f"connect {list(config.connect)}): {error}"
            ) from None
        try:
            if on_land is not None:
                self._declared.append(
                    self._session.declare_subscriber(keys.land_key(swarm), self._on_land_request)
                )
            if supervise:
                self._declared.append(
                    self._session.declare_subscriber(keys.report_selector(swarm), self._on_report)
                )
                self._declared.append(
                    self._session.liveliness().declare_subscriber(
                        keys.liveliness_selector(swarm), self._on_presence, history=True
                    )
                )
        except BaseException:
            self.close()
            raise

    def publish_report(self, report: AgentReport) -> None:
        """Tell the supervisor how this vehicle's agent ended."""
        self._session.put(
            keys.report_key(self._swarm, report.sysid),
            encode_report(report),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    def request_land(self, reason: str) -> None:
        """Ask every agent of the swarm to land now."""
        self._session.put(
            keys.land_key(self._swarm),
            encode_land_request(reason),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    def reports(self) -> dict[int, AgentReport]:
        """Every report received so far, by system id."""
        with self._lock:
            return dict(self._reports)

    def appeared(self) -> frozenset[int]:
        """System ids whose agents have declared their liveliness token (present now or not)."""
        with self._lock:
            return frozenset(self._appeared)

    def alive(self) -> frozenset[int]:
        """System ids whose agents are present now."""
        with self._lock:
            return frozenset(self._alive)

    def _on_report(self, sample: zenoh.Sample) -> None:
        sysid = keys.sysid_from_report_key(self._swarm, str(sample.key_expr))
        try:
            report = decode_report(sample.payload.to_bytes())
        except CodecError as error:
            _LOG.warning("a malformed agent report on %s was dropped: %s", sample.key_expr, error)
            return
        if sysid is None or report.sysid != sysid:
            _LOG.warning("an agent report on %s names vehicle %s: dropped", sample.key_expr, report.sysid)
            return
        with self._lock:
            self._reports.setdefault(sysid, report)

    def _on_land_request(self, sample: zenoh.Sample) -> None:
        try:
            reason = decode_land_request(sample.payload.to_bytes())
        except CodecError as error:
            _LOG.warning("a malformed land request was dropped: %s", error)
            return
        assert self._on_land is not None
        self._on_land(reason)

    def _on_presence(self, sample: zenoh.Sample) -> None:
        sysid = keys.sysid_from_liveliness_key(self._swarm, str(sample.key_expr))
        if sysid is None or sysid == GCS_SYSTEM_ID:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._appeared.add(sysid)
                self._alive.add(sysid)
            else:
                self._alive.discard(sysid)

    def close(self) -> None:
        """Undeclare the subscriptions and give the session back (safe twice, never raises)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for entity in reversed(self._declared):
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
        _POOL.release(self._config)

    def __enter__(self) -> ReportChannel:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
