"""N simulated vehicles on the network: one Fleet, one MAVLink endpoint and transport per vehicle.

The step loop, in a fixed order each control period (rotorpy's lesson: one step order):

1. physics: ``Fleet.step(control_period_us)`` (whole physics steps);
2. events: crash, failsafe, landed … become STATUSTEXTs of the vehicle concerned;
3. telemetry: one ``Fleet.telemetry()``, converted for all vehicles at once
   (:func:`sitl.wire.wire_state`), then vehicle by vehicle: its endpoint frames what its stream
   schedule says is due, stamped with the new simulated time, and its transport sends that with
   the step's events in one write, so a vehicle's GCS can start on the step while the next
   vehicle's telemetry is framed;
4. commands: sockets are served until the pacer (:mod:`sitl.clock`) allows the next period.

Lockstep gating: the vehicles under offboard control at the new step gate the clock until they
echo it. A command accepted in between (a switch to LAND, a disarm) rechecks that vehicle at
once, so one that left offboard control stops gating without waiting for the grace period.

Fault injection: ``silence={sysid: t_us}`` makes a vehicle go silent from simulated time
``t_us`` on, like a dead radio: it sends nothing and ignores what it receives, its physics and
autopilot keep running (its setpoint-loss failsafe holds, then lands it), and it never gates the
lockstep clock.

Telemetry is read exactly once per control period, so sensor noise draws do not depend on wall
time and lockstep runs replay exactly. The loop runs in the calling thread; :meth:`Simulator.run`
stops when its ``should_stop`` callable says so, which lets tests run it in a thread and the CLI
stop it from a signal handler.
"""

from __future__ import annotations

import logging
import selectors
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from protocols import frames
from protocols.errors import UserError
from protocols.mavlink_profile import (
    DEFAULT_MESSAGE_RATES_HZ,
    MAX_VEHICLES,
    system_id_for_index,
    tcp_port,
    udp_port,
)
from protocols.mavlink_signing import LinkSigning
from sitl.clock import Pacer, WallClock, monotonic_s
from sitl.core.events import EventKind, FleetEvent
from sitl.endpoint import VehicleEndpoint
from sitl.fleet_adapter import FleetLike
from sitl.transport import VehicleTransport, dispatch
from sitl.wire import WireState, homes_at, wire_state

PARAM_OMEGA_MAX = "VEH_OMEGA_MAX"
"""The Fleet parameter giving the rotor speed limit (the PWM full scale of SERVO_OUTPUT_RAW)."""

_MAX_POLL_S = 0.05  # upper bound on one wait, so a stop request is seen promptly

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class VehiclePorts:
    """Where one vehicle is served.

    Attributes:
        tcp: ``(host, port)`` of its TCP server; port 0 picks a free port.
        udp_target: ``(host, port)`` it sends UDP to, or None for TCP only.
    """

    tcp: tuple[str, int]
    udp_target: tuple[str, int] | None = None


def conventional_ports(
    count: int, bind_address: str, tcp_base_port: int, udp_base_port: int | None
) -> list[VehiclePorts]:
    """Ports by convention: TCP ``base + 10·i`` (ArduPilot), UDP towards ``base + i`` (PX4).

    A TCP base port of 0 gives every vehicle a free port of its own.
    """
    return [
        VehiclePorts(
            (bind_address, tcp_port(i, tcp_base_port) if tcp_base_port else 0),
            None if udp_base_port is None else (bind_address, udp_port(i, udp_base_port)),
        )
        for i in range(count)
    ]


class Simulator:
    """The fleet, its endpoints and sockets, and the paced step loop.

    Args:
        fleet: the simulated vehicles (``sitl.core.fleet.Fleet`` or anything with its contract).
        ports: one entry per vehicle.
        pacer: when the next control period may run (lockstep or real time).
        control_period_us: simulated time per step, µs; a whole number of physics steps.
        home: the origin of the local NED frame (the world's home); each vehicle's own home is
            its start point (``fleet.start_pos_enu_m``).
        rates_hz: default stream rates by message name.
        silence: system id → simulated time (µs) from which that vehicle is silent.
        clock_s: the wall clock of the sockets' housekeeping (UDP peer expiry, accept pauses).
        signing: system id → that vehicle's MAVLink signing (sitl/endpoint.py); the others are
            unsigned.
        wait_for_clients: simulated time starts only once every vehicle has had a client (TCP or
            UDP): a GCS whose agents start one process each (seconds of imports apiece on a busy
            machine) then finds the same simulated time when they are all there, so a lockstep
            run starts at the same step however long they took.

    Raises:
        UserError: a port cannot be opened (the message names the vehicle and the address), or
            ``silence`` names a vehicle that does not exist or a negative time.
    """

    def __init__(
        self,
        fleet: FleetLike,
        ports: Sequence[VehiclePorts],
        pacer: Pacer,
        control_period_us: int,
        home: frames.GeoPoint,
        *,
        rates_hz: Mapping[str, float] = DEFAULT_MESSAGE_RATES_HZ,
        silence: Mapping[int, int] | None = None,
        clock_s: WallClock = monotonic_s,
        wait_for_clients: bool = False,
        signing: Mapping[int, LinkSigning] | None = None,
    ) -> None:
        if len(ports) != fleet.count:
            raise ValueError(f"{len(ports)} port entries for {fleet.count} vehicles")
        if fleet.count > MAX_VEHICLES:
            raise UserError(
                f"{fleet.count} vehicles cannot share one MAVLink network: system ids run from 1 to "
                f"{MAX_VEHICLES} (255 is the GCS)."
            )
        if control_period_us <= 0:
            raise UserError(f"the control period must be positive, got {control_period_us} µs.")
        self._waiting_for_clients = wait_for_clients
        self._silence_at_us = _silence_by_index(silence or {}, fleet.count)
        self._silent: set[int] = set()
        self.fleet = fleet
        self.control_period_us = control_period_us
        self._pacer = pacer
        self._homes = homes_at(home, fleet.start_pos_enu_m)
        self._selector = selectors.DefaultSelector()
        keys = signing or {}
        self.endpoints = [
            VehicleEndpoint(i, fleet, rates_hz, keys.get(system_id_for_index(i))) for i in range(fleet.count)
        ]
        self.transports: list[VehicleTransport] = []
        try:
            for endpoint, where in zip(self.endpoints, ports, strict=True):
                self.transports.append(
                    VehicleTransport(
                        self._selector,
                        where.tcp,
                        where.udp_target,
                        self._receiver(endpoint),
                        endpoint.forget_peer,
                        clock_s=clock_s,
                    )
                )
        except OSError as error:
            self.close()
            sysid = system_id_for_index(len(self.transports))
            host, port = ports[len(self.transports)].tcp
            raise UserError(
                f"vehicle {sysid}: cannot serve TCP {host}:{port} ({error.strerror}); "
                "choose another --tcp-base-port or --bind address."
            ) from error
        self._offboard: list[bool] = [False] * fleet.count
        # Offboard vehicles that have not answered the current step yet (lockstep), and vehicles
        # with replies queued since the last flush: both kept incrementally, so a step of a large
        # swarm whose answers arrive one by one costs O(N), not O(N²).
        self._unanswered: list[VehicleEndpoint] = []
        # Offboard vehicles whose GCS let a grace period expire, with the echo they had last sent:
        # they stop gating the clock until they answer again, so one silent GCS slows the world by
        # one grace period, not by one per step until the vehicle's own failsafe fires.
        self._lagging: dict[int, int] = {}
        self._gating = False  # some offboard vehicle that is not lagging gates the current step
        self._replied: set[int] = set()
        self.wire: WireState | None = None
        """The telemetry of the current step in wire units (None until :meth:`start`)."""

    def _receiver(self, endpoint: VehicleEndpoint) -> Callable[[Hashable, bytes], None]:
        index, counters = endpoint.index, endpoint.counters

        def receive(peer: Hashable, data: bytes) -> None:
            if index in self._silent:  # a dead radio hears nothing
                return
            accepted = counters.accepted_commands
            endpoint.receive(peer, data)
            self._replied.add(index)
            if counters.accepted_commands != accepted and self._gating:
                self._recheck_gating(index)

        return receive

    def _recheck_gating(self, index: int) -> None:
        """After a command to vehicle ``index``: if it left offboard control, it stops gating now."""
        if not self.fleet.offboard_active()[index]:
            self._unanswered = [e for e in self._unanswered if e.index != index]
            self._gating = bool(self._unanswered)

    # ---- lifecycle ----------------------------------------------------------------------------

    def endpoint_lines(self) -> list[str]:
        """One line per vehicle, ``vehicle <sysid> tcp:<addr>:<port> [udp:<addr>:<port>]``."""
        lines = []
        for endpoint, transport in zip(self.endpoints, self.transports, strict=True):
            host, port = transport.tcp_address
            line = f"vehicle {endpoint.system_id} tcp:{host}:{port}"
            if transport.udp_target is not None:
                line += f" udp:{transport.udp_target[0]}:{transport.udp_target[1]}"
            lines.append(line)
        return lines

    def start(self) -> None:
        """Publish the telemetry of the initial state (time 0), so tools see the vehicles at once."""
        self._publish()

    def run(self, should_stop: Callable[[], bool]) -> None:
        """Serve and step until ``should_stop()`` is true (checked at least every 50 ms)."""
        if self.wire is None:
            self.start()
        while not should_stop():
            self.serve_once()

    def serve_once(self) -> bool:
        """Serve the sockets and, if the pacer allows, run one control period.

        Returns:
            True when simulated time advanced.
        """
        if self._waiting_for_clients:  # the pacer anchors its clock at its first call, after this
            self._waiting_for_clients = any(
                t.client_count == 0 and t.udp_peer_count == 0 for t in self.transports
            )
            if self._waiting_for_clients:
                dispatch(self._selector, _MAX_POLL_S)
                self._flush_replies()
                return False
        t_us = self.fleet.time_us
        delay = self._pacer.delay_s(t_us, self._gating, self.all_answered())
        if delay > 0.0:
            dispatch(self._selector, min(delay, _MAX_POLL_S))
            self._flush_replies()
            return False
        dispatch(self._selector, 0.0)
        for endpoint in self._unanswered:  # the grace period expired before they answered
            self._lagging[endpoint.index] = endpoint.last_setpoint_time_boot_ms
        self.step()
        return True

    def close(self) -> None:
        """Close every socket."""
        for transport in self.transports:
            transport.close()
        self.transports = []
        self._selector.close()

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ---- one control period -------------------------------------------------------------------

    @property
    def offboard(self) -> list[bool]:
        """Which vehicles were under offboard control at the current step (they gate lockstep)."""
        return list(self._offboard)

    @property
    def silent(self) -> list[int]:
        """Vehicles (indices) silenced by fault injection: they send nothing and hear nothing."""
        return sorted(self._silent)

    @property
    def lagging(self) -> list[int]:
        """Offboard vehicles (indices) that let a grace period expire and do not gate the clock."""
        return sorted(self._lagging)

    def all_answered(self) -> bool:
        """True when every offboard vehicle's last setpoint echoes the current ``time_boot_ms``."""
        t_ms = self.fleet.time_us // 1000
        self._unanswered = [e for e in self._unanswered if e.last_setpoint_time_boot_ms != t_ms]
        return not self._unanswered

    def step(self) -> None:
        """Simulate one control period, announce its events, and publish telemetry."""
        for event in self.fleet.step(self.control_period_us):
            self._announce(event)
        self._publish()
        self._pacer.advanced(self.fleet.time_us)

    def _announce(self, event: FleetEvent) -> None:
        endpoint = self.endpoints[event.index]
        endpoint.announce(int(event.severity), event.text)
        if event.kind is EventKind.FAILSAFE:
            endpoint.failsafe_active = True
        elif event.kind is EventKind.DISARMED:
            endpoint.failsafe_active = False

    def _publish(self) -> None:
        """Read the telemetry once, update who gates the clock, and send each vehicle's packets."""
        telemetry = self.fleet.telemetry()
        for index, silent_from_us in self._silence_at_us.items():
            if telemetry.t_us >= silent_from_us:
                self._silent.add(index)
        self._offboard = np.asarray(telemetry.offboard_active, dtype=bool).tolist()
        self._lagging = {
            index: echo
            for index, echo in self._lagging.items()
            if self._offboard[index] and self.endpoints[index].last_setpoint_time_boot_ms == echo
        }
        self._unanswered = [
            e
            for e, offboard in zip(self.endpoints, self._offboard, strict=True)
            if offboard and e.index not in self._lagging and e.index not in self._silent
        ]
        self._gating = bool(self._unanswered)
        wire = self.wire = wire_state(telemetry, self._homes, self.fleet.get_param(PARAM_OMEGA_MAX))
        silent = self._silent
        for endpoint, transport in zip(self.endpoints, self.transports, strict=True):
            if endpoint.index in silent:
                endpoint.take_outgoing()  # a dead radio: its events are dropped
                continue
            try:
                streams = endpoint.publish(wire, transport.links())
            except Exception:  # one vehicle's telemetry must not stop the others'
                endpoint.counters.publish_faults += 1
                _log.exception("vehicle %d: telemetry could not be sent; dropped", endpoint.system_id)
                streams = {}
            transport.send(endpoint.take_outgoing(), streams)
        self._replied.clear()

    def _flush_replies(self) -> None:
        """Send the replies of the vehicles that received something since the last flush."""
        for i in self._replied:
            packets = self.endpoints[i].take_outgoing()
            if packets:
                self.transports[i].send(packets)
        self._replied.clear()


def _silence_by_index(silence: Mapping[int, int], count: int) -> dict[int, int]:
    """``{sysid: t_us}`` as ``{index: t_us}``, checked against the fleet (UserError names the vehicle)."""
    by_index = {}
    for sysid, t_us in silence.items():
        if not 1 <= sysid <= count:
            raise UserError(f"silence: there is no vehicle {sysid} (system ids 1 to {count}).")
        if t_us < 0:
            raise UserError(f"silence: vehicle {sysid} cannot go silent at a negative time ({t_us} µs).")
        by_index[sysid - 1] = int(t_us)
    return by_index
