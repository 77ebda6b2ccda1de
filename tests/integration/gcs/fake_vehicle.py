"""A scripted MAVLink vehicle on a loopback TCP port, for testing the GCS link and router alone.

It serves one client, answers COMMAND_LONG with a configurable result (or not at all, to test
retries), PARAM_REQUEST_READ from a parameter table, and sends a heartbeat whenever asked. It runs
its own thread and is driven by what it receives, not by a clock.
"""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Callable

from protocols.mavlink_dialect import mavlink


class FakeVehicle:
    """A MAVLink peer with system id ``sysid`` listening on a free loopback TCP port."""

    def __init__(self, sysid: int = 2, params: dict[str, float] | None = None) -> None:
        self.sysid = sysid
        self.params = dict(params or {})
        self.command_result: Callable[[int], int | None] = lambda _cmd: mavlink.MAV_RESULT_ACCEPTED
        self.received: list[mavlink.MAVLink_message] = []
        self._server = socket.create_server(("127.0.0.1", 0))
        self.port = self._server.getsockname()[1]
        self._client: socket.socket | None = None
        self._connected = threading.Event()
        self._stop = threading.Event()
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    @property
    def connection(self) -> str:
        """The pymavlink connection string of this vehicle."""
        return f"tcp:127.0.0.1:{self.port}"

    def wait_connected(self, timeout_s: float = 5.0) -> None:
        """Block until the GCS has connected."""
        assert self._connected.wait(timeout_s), "the GCS never connected"

    def send(self, message: mavlink.MAVLink_message) -> None:
        """Send one message to the GCS."""
        self.send_raw(message.pack(self._mav))

    def send_raw(self, data: bytes) -> None:
        """Send bytes as they are (to test corrupt frames)."""
        self.wait_connected()
        assert self._client is not None
        with self._lock:
            self._client.sendall(data)

    def heartbeat(self, custom_mode: int = 0, armed: bool = False) -> None:
        """Send one heartbeat in the given mode and armed state."""
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        )
        self.send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_QUADROTOR,
                mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                base,
                custom_mode,
                mavlink.MAV_STATE_STANDBY,
                3,
            )
        )

    def disconnect(self) -> None:
        """Close the client connection (the GCS sees end of stream)."""
        if self._client is not None:
            with contextlib.suppress(OSError):
                self._client.shutdown(socket.SHUT_RDWR)
            self._client.close()

    def close(self) -> None:
        """Stop serving."""
        self._stop.set()
        self.disconnect()
        self._server.close()
        self._thread.join(timeout=5.0)

    def _serve(self) -> None:
        self._server.settimeout(5.0)
        try:
            self._client, _ = self._server.accept()
        except OSError:
            return
        self._connected.set()
        while not self._stop.is_set():
            try:
                data = self._client.recv(65536)
            except OSError:
                return
            if not data:
                return
            for message in self._parser.parse_buffer(data) or ():
                self.received.append(message)
                self._answer(message)

    def _answer(self, message: mavlink.MAVLink_message) -> None:
        kind = message.get_type()
        if kind == "COMMAND_LONG":
            result = self.command_result(message.command)
            if result is not None:
                self.send(mavlink.MAVLink_command_ack_message(message.command, result))
        elif kind == "PARAM_REQUEST_READ" and message.param_id in self.params:
            index = sorted(self.params).index(message.param_id)
            self.send(
                mavlink.MAVLink_param_value_message(
                    message.param_id.encode("ascii"),
                    self.params[message.param_id],
                    mavlink.MAV_PARAM_TYPE_REAL32,
                    len(self.params),
                    index,
                )
            )
