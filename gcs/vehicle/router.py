"""Message routing for one vehicle link: a dispatch table, "expect a message matching X" waits,
commands with COMMAND_ACK and retries, parameter reads, message intervals, heartbeat tracking and
link-loss detection.

The link decodes only the messages the router has a use for: those with a handler or an
expectation (ever registered); every other frame is still logged and still counts as a sign of
life for link-loss detection.

The router is single-threaded by design: whoever owns the link (an agent) calls :meth:`Router.pump`
or one of the blocking helpers, which read the link and run the handlers on the caller's thread.
Waits are "expectations" registered before the request is sent, so a reply that arrives in the
same chunk as other traffic is never missed. All times come from an injected clock (seconds,
monotonic), so tests can drive timeouts without sleeping.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from gcs.vehicle.link import Received, VehicleLink
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import AUTOPILOT_COMPONENT_ID, CopterMode

Message = mavlink.MAVLink_message
Handler = Callable[[Message], None]
Predicate = Callable[[Message], bool]

_FORCE_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2 that overrides the vehicle's checks
_RESULT_NAMES = {value: entry.name for value, entry in mavlink.enums["MAV_RESULT"].items()}


class LinkTimeoutError(TimeoutError):
    """An expected message did not arrive in time (the message names the vehicle and what)."""


class CommandError(RuntimeError):
    """The vehicle answered a command with a result other than ACCEPTED."""

    def __init__(self, message: str, result: int) -> None:
        super().__init__(message)
        self.result = result


@dataclass
class VehicleStatus:
    """What the last heartbeats and status messages said about the vehicle.

    Attributes:
        mode: ArduPilot Copter custom mode number, None before the first heartbeat.
        armed: the SAFETY_ARMED bit of the last heartbeat.
        system_status: MAV_STATE of the last heartbeat.
        landed_state: MAV_LANDED_STATE of the last EXTENDED_SYS_STATE, None if never received.
        last_heartbeat_s: clock time of the last heartbeat, None if never received.
        last_message_s: clock time of the last message of any kind from the vehicle.
        time_boot_ms: the newest ``time_boot_ms`` seen in the vehicle's telemetry.
        autopilot: MAV_AUTOPILOT of the last heartbeat, None before the first.
        heartbeats: how many heartbeats have arrived.
        foreign_messages: messages from other system ids on this link, ignored (another vehicle,
            a radio, or a forgery).
    """

    mode: int | None = None
    armed: bool = False
    system_status: int | None = None
    landed_state: int | None = None
    last_heartbeat_s: float | None = None
    last_message_s: float | None = None
    time_boot_ms: int = 0
    autopilot: int | None = None
    heartbeats: int = 0
    foreign_messages: int = 0


class Expectation:
    """A pending wait for the next message of ``msg_type`` that satisfies ``predicate``."""

    __slots__ = ("message", "msg_type", "predicate")

    def __init__(self, msg_type: str, predicate: Predicate | None) -> None:
        self.msg_type = msg_type
        self.predicate = predicate
        self.message: Message | None = None

    @property
    def done(self) -> bool:
        """True once a matching message has arrived."""
        return self.message is not None


class Router:
    """Dispatch, request/reply and vehicle status for one link.

    Args:
        link: the vehicle's connection.
        target_system: the vehicle's MAVLink system id; messages from other systems are ignored.
        target_component: the autopilot's component id.
        clock_s: monotonic clock in seconds used for every timeout and for link-loss detection.
        link_loss_timeout_s: the vehicle counts as lost when nothing at all has arrived from it for
            this long (heartbeats and telemetry both count).
    """

    def __init__(
        self,
        link: VehicleLink,
        target_system: int,
        target_component: int = AUTOPILOT_COMPONENT_ID,
        *,
        clock_s: Callable[[], float] = time.monotonic,
        link_loss_timeout_s: float = 2.0,
    ) -> None:
        self.link = link
        self.target_system = target_system
        self.target_component = target_component
        self.clock_s = clock_s
        self.link_loss_timeout_s = link_loss_timeout_s
        self.status = VehicleStatus()
        self._handlers: dict[str, list[Handler]] = {}
        self._expectations: list[Expectation] = []
        self._decode: set[int] = set()  # ids of the message types handled or ever expected
        self._created_s = clock_s()
        self.on("HEARTBEAT", self._on_heartbeat)
        self.on("EXTENDED_SYS_STATE", self._on_extended_sys_state)

    # --- dispatch ----------------------------------------------------------------------------

    def on(self, msg_type: str, handler: Handler) -> None:
        """Call ``handler(message)`` for every message of ``msg_type`` from the vehicle."""
        self._handlers.setdefault(msg_type, []).append(handler)
        self._wants(msg_type)

    def expect(self, msg_type: str, predicate: Predicate | None = None) -> Expectation:
        """Register a wait for the next ``msg_type`` message matching ``predicate``.

        Register it before sending the request that causes the reply.
        """
        expectation = Expectation(msg_type, predicate)
        self._expectations.append(expectation)
        self._wants(msg_type)
        return expectation

    def _wants(self, msg_type: str) -> None:
        """Have the link decode ``msg_type`` (a name the dialect does not know never arrives decoded)."""
        message_id = getattr(mavlink, f"MAVLINK_MSG_ID_{msg_type}", None)
        if message_id is not None:
            self._decode.add(message_id)

    def dispatch(self, message: Received) -> None:
        """Run the handlers and pending expectations for one received message (or undecoded frame)."""
        if message.get_srcSystem() != self.target_system:
            self.status.foreign_messages += 1
            return
        self.status.last_message_s = self.clock_s()
        msg_type = message.get_type()
        for handler in self._handlers.get(msg_type, ()):
            handler(message)
        if self._expectations:
            for expectation in self._expectations:
                if expectation.msg_type == msg_type and (
                    expectation.predicate is None or expectation.predicate(message)
                ):
                    expectation.message = message
            self._expectations = [e for e in self._expectations if not e.done]

    def pump(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for data, read it and dispatch it; returns the message count."""
        messages = self.link.read(self._decode, timeout_s)
        for message in messages:
            self.dispatch(message)
        return len(messages)

    def wait(self, expectation: Expectation, timeout_s: float, what: str) -> Message:
        """Pump the link until ``expectation`` is met.

        Raises:
            LinkTimeoutError: after ``timeout_s`` seconds without a match; ``what`` names the wait.
        """
        deadline = self.clock_s() + timeout_s
        while not expectation.done:
            remaining = deadline - self.clock_s()
            if remaining <= 0.0:
                self.cancel(expectation)
                raise LinkTimeoutError(f"{self.link.name}: no {what} within {timeout_s:g} s")
            self.pump(remaining)
        assert expectation.message is not None
        return expectation.message

    def cancel(self, expectation: Expectation) -> None:
        """Forget a pending expectation."""
        self._expectations = [e for e in self._expectations if e is not expectation]

    # --- status ------------------------------------------------------------------------------

    def _on_heartbeat(self, message: Message) -> None:
        status = self.status
        status.mode = message.custom_mode
        status.armed = bool(message.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        status.system_status = message.system_status
        status.autopilot = message.autopilot
        status.heartbeats += 1
        status.last_heartbeat_s = status.last_message_s

    def _on_extended_sys_state(self, message: Message) -> None:
        self.status.landed_state = message.landed_state

    def silence_s(self) -> float:
        """Seconds since anything arrived from the vehicle (since creation if nothing ever did)."""
        last = self.status.last_message_s
        return self.clock_s() - (self._created_s if last is None else last)

    def link_lost(self) -> bool:
        """True when nothing has arrived from the vehicle for the link-loss timeout."""
        return self.silence_s() > self.link_loss_timeout_s

    def wait_heartbeat(self, timeout_s: float) -> Message:
        """Wait for the vehicle's next heartbeat (raises :class:`LinkTimeoutError`)."""
        return self.wait(self.expect("HEARTBEAT"), timeout_s, "heartbeat")

    def send_heartbeat(self) -> None:
        """Tell the vehicle a ground station is there (autopilots use it for GCS-loss failsafes)."""
        self.link.send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
            )
        )

    # --- requests ----------------------------------------------------------------------------

    def command_long(
        self,
        command: int,
        params: tuple[float, ...] = (),
        *,
        retries: int = 3,
        timeout_s: float = 1.0,
        check: bool = True,
    ) -> int:
        """Send COMMAND_LONG and wait for its COMMAND_ACK, resending up to ``retries`` times.

        Args:
            command: MAV_CMD number.
            params: up to seven parameters (missing ones are 0).
            retries: how many times to resend after a timeout (``confirmation`` counts them).
            timeout_s: wait for the ACK after each send, in seconds.
            check: raise :class:`CommandError` unless the result is MAV_RESULT_ACCEPTED.

        Returns:
            The MAV_RESULT of the ACK.

        Raises:
            LinkTimeoutError: no ACK after all retries.
            CommandError: the vehicle refused (with ``check``).
        """
        pending = PendingCommand(self, command, params, retries=retries, timeout_s=timeout_s, check=check)
        while (result := pending.poll()) is None:
            self.pump(pending.remaining_s())
        return result

    def arm(self, *, force: bool = False, timeout_s: float = 1.0) -> None:
        """Arm the motors (raises :class:`CommandError` when the vehicle refuses)."""
        self.command_long(*arm_command(force=force), timeout_s=timeout_s)

    def disarm(self, *, force: bool = False, timeout_s: float = 1.0) -> None:
        """Disarm the motors; ``force`` disarms even in flight (emergency stop)."""
        self.command_long(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, _FORCE_MAGIC if force else 0.0), timeout_s=timeout_s
        )

    def set_mode(self, mode: CopterMode, *, timeout_s: float = 1.0) -> None:
        """Switch to an ArduPilot Copter custom mode with MAV_CMD_DO_SET_MODE."""
        self.command_long(
            mavlink.MAV_CMD_DO_SET_MODE,
            (float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mode)),
            timeout_s=timeout_s,
        )

    def read_param(self, name: str, *, retries: int = 3, timeout_s: float = 1.0) -> float:
        """Read one parameter by name with PARAM_REQUEST_READ.

        Raises:
            LinkTimeoutError: the vehicle never answered with that parameter (e.g. it has no such
                parameter: MAVLink has no negative reply for reads).
        """
        request = mavlink.MAVLink_param_request_read_message(
            self.target_system, self.target_component, name.encode("ascii"), -1
        )
        return self._param_exchange(name, request, f"PARAM_VALUE {name}", retries, timeout_s)

    def set_param(self, name: str, value: float, *, retries: int = 3, timeout_s: float = 1.0) -> float:
        """Set one parameter with PARAM_SET; returns the value the vehicle echoes (now in effect).

        Raises:
            LinkTimeoutError: no PARAM_VALUE echo after all retries.
        """
        request = mavlink.MAVLink_param_set_message(
            self.target_system,
            self.target_component,
            name.encode("ascii"),
            float(value),
            mavlink.MAV_PARAM_TYPE_REAL32,
        )
        return self._param_exchange(name, request, f"PARAM_VALUE {name} after PARAM_SET", retries, timeout_s)

    def _param_exchange(
        self, name: str, request: Message, what: str, retries: int, timeout_s: float
    ) -> float:
        """Send ``request`` until a PARAM_VALUE of ``name`` answers it (the reply to reads and sets)."""
        for attempt in range(retries + 1):
            reply = self.expect("PARAM_VALUE", lambda m: m.param_id == name)
            self.link.send(request)
            try:
                return float(self.wait(reply, timeout_s, what).param_value)
            except LinkTimeoutError:
                if attempt == retries:
                    raise
        raise AssertionError("unreachable")

    def set_message_interval(self, message_id: int, rate_hz: float, *, timeout_s: float = 1.0) -> None:
        """Ask the vehicle to stream ``message_id`` at ``rate_hz`` (0 stops it)."""
        interval_us = -1.0 if rate_hz <= 0.0 else 1e6 / rate_hz
        self.command_long(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (float(message_id), interval_us), timeout_s=timeout_s
        )


def arm_command(*, force: bool = False) -> tuple[int, tuple[float, ...]]:
    """The MAV_CMD and parameters that arm the motors (``force`` overrides the vehicle's checks)."""
    return mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, _FORCE_MAGIC if force else 0.0)


class PendingCommand:
    """A COMMAND_LONG sent at once and its COMMAND_ACK awaited, resent after each timeout, for a
    caller that must not block on it (the arguments are those of :meth:`Router.command_long`,
    which is this and a pump loop). It advances only when polled; the router's pump delivers the
    ACK like any message.
    """

    def __init__(
        self,
        router: Router,
        command: int,
        params: tuple[float, ...] = (),
        *,
        retries: int = 3,
        timeout_s: float = 1.0,
        check: bool = True,
    ) -> None:
        self._router = router
        self._command = command
        self._params = (tuple(float(p) for p in params) + (0.0,) * 7)[:7]
        self._retries, self._timeout_s, self._check = retries, timeout_s, check
        enums = mavlink.enums["MAV_CMD"]
        self.name = enums[command].name if command in enums else str(command)
        self._attempt = -1
        self._in_progress = False  # the vehicle said IN_PROGRESS: wait for its final ACK, no resend
        self._send()

    def _send(self) -> None:
        self._attempt += 1
        self._expect()
        self._router.link.send(
            mavlink.MAVLink_command_long_message(
                self._router.target_system,
                self._router.target_component,
                self._command,
                self._attempt,
                *self._params,
            )
        )

    def _expect(self) -> None:
        command = self._command
        self._ack = self._router.expect("COMMAND_ACK", lambda m: m.command == command)
        self._deadline_s = self._router.clock_s() + self._timeout_s

    def remaining_s(self) -> float:
        """Seconds until the current attempt times out (at least 0)."""
        return max(self._deadline_s - self._router.clock_s(), 0.0)

    def poll(self) -> int | None:
        """The final MAV_RESULT once it has come, None while waiting (resending after a timeout).

        Raises:
            LinkTimeoutError: no ACK after all retries.
            CommandError: the vehicle refused (with ``check``).
        """
        reply = self._ack.message
        if reply is None:
            if self.remaining_s() > 0.0:
                return None
            self._router.cancel(self._ack)
            if self._attempt == self._retries:
                what = f"{'final ' if self._in_progress else ''}COMMAND_ACK for {self.name}"
                raise LinkTimeoutError(f"{self._router.link.name}: no {what} within {self._timeout_s:g} s")
            self._in_progress = False
            self._send()
            return None
        if reply.result == mavlink.MAV_RESULT_IN_PROGRESS:
            self._in_progress = True
            self._expect()
            return None
        result = int(reply.result)
        if self._check and result != mavlink.MAV_RESULT_ACCEPTED:
            raise CommandError(
                f"{self._router.link.name} refused {self.name}: {_RESULT_NAMES.get(result, result)}", result
            )
        return result
