"""MAVLink forwarding to the ecosystem's own tools: every vehicle's telemetry, each frame as it came
under the vehicle's own system id, written to one or more pymavlink outputs (``udpout:HOST:PORT``,
``tcpin:0.0.0.0:5763``, ``udpin:...``, a serial port), so QGroundControl or MAVProxy shows the
whole swarm while swarm-gcs flies it.

A :class:`Forwarder` is a vehicle tap (:class:`gcs.agents.agent.VehicleTap`): the agents' links
hand it every message they log, on the step driver's thread, and it writes the frame's bytes to
each output (a non-blocking ``sendto``, a few microseconds; a full socket drops the frame rather
than slow the flight).

What the tools send back is read on a thread of the forwarder's own. Read-only (the default):
nothing reaches a vehicle; a COMMAND_LONG or COMMAND_INT addressed to one is answered with a
COMMAND_ACK ``MAV_RESULT_DENIED`` in that vehicle's name (so the tool says "denied" at once rather
than retrying), everything else addressed to a vehicle is dropped; all are counted in
:attr:`Forwarder.refused`. With ``allow_commands`` every message addressed to a vehicle (or to all:
target 0) is sent on to it through its agent's link, as from the GCS (a tool's mode change or
disarm then acts on a flying swarm: the agents see it as a pilot's and land the others).
Heartbeats and messages addressed to nobody in the swarm are never passed on.
"""

from __future__ import annotations

import contextlib
import select
import threading
from collections.abc import Sequence
from typing import TYPE_CHECKING

from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink, mavutil

if TYPE_CHECKING:  # the run package reaches vehicles through the agents; these are only the tap's types
    from gcs.vehicle.link import Received, VehicleLink

_POLL_S = 0.2  # how often the reader thread looks at its stop flag
_COMMANDS = ("COMMAND_LONG", "COMMAND_INT")
_AUTOPILOT_COMPONENT = 1


class Forwarder:
    """Forward every vehicle's telemetry to ``outputs`` (module docstring); a context manager.

    Args:
        outputs: pymavlink connection strings, e.g. ``["udpout:127.0.0.1:14550"]``.
        allow_commands: pass what the tools address to a vehicle on to it (default: refuse).

    Raises:
        UserError: an output cannot be opened (naming it).
    """

    def __init__(self, outputs: Sequence[str], *, allow_commands: bool = False) -> None:
        self.allow_commands = allow_commands
        self.refused = 0
        self.passed = 0
        self.forwarded = 0
        self._links: dict[int, VehicleLink] = {}
        self._acks: dict[int, mavlink.MAVLink] = {}
        self._outputs: list = []
        try:
            for output in outputs:
                try:
                    self._outputs.append(mavutil.mavlink_connection(output, autoreconnect=True))
                except (OSError, ValueError) as error:
                    raise UserError(f"--mavlink-out {output!r}: cannot open it: {error}.") from None
        except UserError:
            self.close()
            raise
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_tools, name="mavlink-forwarding", daemon=True)
        self._reader.start()

    # --- the tap ----------------------------------------------------------------------------------

    def attach(self, sysid: int, link: VehicleLink) -> None:
        """Remember the vehicle's link: commands the tools may send it go through it."""
        self._links[sysid] = link

    def received(self, sysid: int, message: Received) -> None:
        """Write the frame, as the vehicle sent it, to every output."""
        data = message.get_msgbuf()
        for output in self._outputs:
            output.write(data)
        self.forwarded += 1

    # --- what the tools send ----------------------------------------------------------------------

    def _read_tools(self) -> None:
        by_fd = {output.fd: output for output in self._outputs if getattr(output, "fd", None) is not None}
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select(list(by_fd), [], [], _POLL_S)
            except (OSError, ValueError):
                return  # closed under us
            for fd in ready:
                output = by_fd[fd]
                with contextlib.suppress(OSError):
                    while (message := output.recv_msg()) is not None:
                        self._from_tool(output, message)

    def _from_tool(self, output: object, message: mavlink.MAVLink_message) -> None:
        kind = message.get_type()
        target = getattr(message, "target_system", None)
        if kind in ("HEARTBEAT", "BAD_DATA") or target is None:
            return
        targets = list(self._links) if target == 0 else [target] if target in self._links else []
        if not targets:
            return
        if not self.allow_commands:
            self.refused += 1
            if kind in _COMMANDS:
                for sysid in targets:
                    output.write(self._denied(sysid, message.command))  # type: ignore[attr-defined]
            return
        for sysid in targets:
            self._links[sysid].send(message)
            self.passed += 1

    def _denied(self, sysid: int, command: int) -> bytes:
        """A COMMAND_ACK refusing ``command``, framed in vehicle ``sysid``'s name."""
        mav = self._acks.get(sysid)
        if mav is None:
            mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=_AUTOPILOT_COMPONENT)
            self._acks[sysid] = mav
        return mavlink.MAVLink_command_ack_message(command, mavlink.MAV_RESULT_DENIED).pack(mav)

    # --- life -------------------------------------------------------------------------------------

    def close(self) -> None:
        """Stop reading and close the outputs (idempotent)."""
        stop = getattr(self, "_stop", None)
        if stop is not None:
            stop.set()
            self._reader.join()
        for output in self._outputs:
            with contextlib.suppress(OSError):
                output.close()
        self._outputs = []

    def __enter__(self) -> Forwarder:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
