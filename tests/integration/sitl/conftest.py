"""Helpers for the SITL integration tests: an in-process simulator on free ports, and clients.

The simulator runs in a background thread on ports the OS picks (TCP port 0), so these tests never
collide with other engineers' tests or a running ``swarm-gcs sitl``; UDP targets are ports that
the test's own ``udpin`` connections have bound. Every wait is on a condition with a timeout.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest

from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from sitl.factory import build_simulator
from sitl.simulator import Simulator, VehiclePorts

TIMEOUT_S = 20.0
LOCALHOST = "127.0.0.1"


class RunningSimulator:
    """A simulator serving in a background thread; stop it with :meth:`stop` (the fixture does)."""

    def __init__(self, simulator: Simulator) -> None:
        self.sim = simulator
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._clients: list[Any] = []
        self._thread = threading.Thread(target=self._run, name="sitl", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            self.sim.run(self._stop.is_set)
        except BaseException as error:  # surfaced by stop(), so a crash fails the test
            self._error = error

    def tcp_port(self, index: int) -> int:
        """The TCP port vehicle ``index`` serves."""
        return self.sim.transports[index].tcp_address[1]

    def counters(self, index: int) -> Any:
        """Vehicle ``index``'s endpoint counters."""
        return self.sim.endpoints[index].counters

    def close_with(self, connection: Any) -> Any:
        """Have :meth:`stop` close a client of this simulator; returns it.

        A test that fails before its own ``close`` would otherwise leave the socket to the
        garbage collector, whose ResourceWarning then fails whichever test is running then.
        """
        self._clients.append(connection)
        return connection

    def serving(self) -> bool:
        """True while the simulator's loop runs (a crash of the loop ends it)."""
        return self._thread.is_alive() and self._error is None

    def stop(self) -> None:
        """Stop the loop, join the thread, close the sockets; re-raise a crash of the loop.

        A message whose handling raised is logged and dropped by the endpoint so that the
        simulator serves on; here it is a bug, and fails the test.
        """
        for connection in self._clients:
            connection.close()
        self._stop.set()
        self._thread.join(TIMEOUT_S)
        assert not self._thread.is_alive(), "the simulator thread did not stop"
        self.sim.close()
        if self._error is not None:
            raise self._error
        faults = {
            e.system_id: e.counters.handler_faults for e in self.sim.endpoints if e.counters.handler_faults
        }
        assert not faults, f"handling a message raised (logged above), by vehicle: {faults}"


@contextmanager
def running_simulator(
    count: int, udp_targets: dict[int, int] | None = None, **options: Any
) -> Iterator[RunningSimulator]:
    """Build and run a simulator of ``count`` vehicles on free TCP ports.

    Args:
        count: number of vehicles.
        udp_targets: vehicle index → local UDP port it should send to.
        options: passed to :func:`sitl.factory.build_simulator`.
    """
    udp_targets = udp_targets or {}
    ports = [
        VehiclePorts((LOCALHOST, 0), (LOCALHOST, udp_targets[i]) if i in udp_targets else None)
        for i in range(count)
    ]
    running = RunningSimulator(build_simulator(count, ports=ports, **options))
    try:
        yield running
    finally:
        running.stop()


@pytest.fixture
def sitl_factory() -> Iterator[Callable[..., RunningSimulator]]:
    """Start simulators with :func:`running_simulator`'s arguments; all are stopped afterwards."""
    stack: list[Any] = []

    def start(count: int, **options: Any) -> RunningSimulator:
        context = running_simulator(count, **options)
        stack.append(context)
        return context.__enter__()

    yield start
    while stack:
        stack.pop().__exit__(None, None, None)


def tcp_client(running: RunningSimulator, index: int) -> Any:
    """A pymavlink GCS connection to vehicle ``index`` over TCP, after its first HEARTBEAT."""
    connection = mavutil.mavlink_connection(
        f"tcp:{LOCALHOST}:{running.tcp_port(index)}",
        source_system=GCS_SYSTEM_ID,
        source_component=GCS_COMPONENT_ID,
        autoreconnect=False,
    )
    running.close_with(connection)
    wait_for(connection, "HEARTBEAT")
    return connection


def udp_listener() -> tuple[Any, int]:
    """A pymavlink ``udpin`` connection on a free local port, and that port."""
    connection = mavutil.mavlink_connection(
        f"udpin:{LOCALHOST}:0", source_system=GCS_SYSTEM_ID, source_component=GCS_COMPONENT_ID
    )
    return connection, connection.port.getsockname()[1]


def wait_for(
    connection: Any,
    message_type: str | list[str],
    condition: Callable[[Any], bool] = lambda _m: True,
    timeout_s: float = TIMEOUT_S,
) -> Any:
    """The first message of ``message_type`` that satisfies ``condition``; fails on timeout."""
    deadline = time.monotonic() + timeout_s
    while (remaining := deadline - time.monotonic()) > 0:
        message = connection.recv_match(type=message_type, blocking=True, timeout=min(remaining, 0.5))
        if message is not None and condition(message):
            return message
    pytest.fail(f"no {message_type} satisfying the condition within {timeout_s} s")


def newest(connection: Any, message_type: str, after_ms: int = -1) -> Any:
    """The newest ``message_type`` with ``time_boot_ms > after_ms``, skipping older buffered ones.

    A GCS answering lockstep steps must answer the step the simulator is at, not a backlog built
    up while it was busy elsewhere.
    """
    message = wait_for(connection, message_type, lambda m: m.time_boot_ms > after_ms)
    while (later := connection.recv_match(type=message_type, blocking=False)) is not None:
        message = later
    return message


def discard_backlog(connection: Any) -> None:
    """Drop the datagrams a ``udpin`` link has queued unread, before a command whose ACK matters.

    A UDP link left unread while the test serves another vehicle (at 20x real time) fills its
    kernel receive buffer, and the kernel then drops what arrives next: the ACK awaited. Reading
    the backlog through pymavlink can be slower than the simulator sends, so it is dropped raw.
    TCP links lose nothing (the simulator's side waits), and are left alone.
    """
    port = getattr(connection, "port", None)
    if not isinstance(port, socket.socket) or port.type != socket.SOCK_DGRAM:
        return
    was_blocking = port.getblocking()
    port.setblocking(False)
    try:
        while port.recv(65536):
            pass
    except BlockingIOError:
        pass
    finally:
        port.setblocking(was_blocking)


def command(connection: Any, target: int, command_id: int, *params: float) -> Any:
    """Send a COMMAND_LONG to system ``target`` and return its COMMAND_ACK."""
    values = [*params, *([0.0] * (7 - len(params)))]
    discard_backlog(connection)
    connection.mav.command_long_send(target, 1, command_id, 0, *values)
    return wait_for(connection, "COMMAND_ACK", lambda ack: ack.command == command_id)


def read_param(connection: Any, target: int, name: str) -> float:
    """A parameter's value over PARAM_REQUEST_READ (also a cheap "are you still there" ping)."""
    connection.mav.param_request_read_send(target, 1, name.encode("ascii"), -1)
    return float(wait_for(connection, "PARAM_VALUE", lambda m: m.param_id == name).param_value)


def arm_guided(connection: Any, target: int) -> None:
    """Switch to GUIDED by name (pymavlink's ArduPilot mode table) and arm; both must be ACCEPTED."""
    discard_backlog(connection)
    connection.set_mode("GUIDED")
    ack = wait_for(connection, "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    ack = command(connection, target, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED


def take_off(connection: Any, target: int, altitude_m: float) -> Any:
    """Command a takeoff and wait until LOCAL_POSITION_NED is within 0.3 m of the altitude."""
    command_take_off(connection, target, altitude_m)
    return wait_for_altitude(connection, altitude_m)


def command_take_off(connection: Any, target: int, altitude_m: float) -> None:
    """Command a takeoff to ``altitude_m``; the ACK must be ACCEPTED."""
    ack = command(connection, target, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude_m)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, ack


def wait_for_altitude(connection: Any, altitude_m: float) -> Any:
    """The first LOCAL_POSITION_NED within 0.3 m of ``altitude_m``."""
    return wait_for(connection, "LOCAL_POSITION_NED", lambda m: abs(-m.z - altitude_m) < 0.3, timeout_s=60)
