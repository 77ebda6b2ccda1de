"""A vehicle tap that remembers what the neighbour states do not say: each vehicle's flight mode and
armed bit from its own HEARTBEAT, when its link last brought anything (link health), and its
newest LOCAL_POSITION_NED (the agents stop publishing states when they land the swarm on an
abort; the vehicle's own telemetry goes on down to the ground).

It runs on the step driver's thread for every message of every vehicle, so it does the least it
can: one clock read and a dictionary store per message, and a few field reads per HEARTBEAT and
LOCAL_POSITION_NED.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from gcs.vehicle.link import Received, VehicleLink
from protocols.frames import ned_to_enu
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_framing import decode_frame
from protocols.mavlink_profile import CopterMode

_HEARTBEAT_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_LOCAL_POSITION_ID = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_ARMED_BIT = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


@dataclass(frozen=True)
class LinkStatus:
    """What one vehicle's link last said.

    Attributes:
        last_message_s: monotonic time of the last message received from it (any kind).
        mode: its flight mode's name (ArduPilot Copter numbers) or ``"mode <n>"``; None before a HEARTBEAT.
        armed: the SAFETY_ARMED bit of its last HEARTBEAT; None before one.
        local_enu_m: its last LOCAL_POSITION_NED as ENU metres in the vehicle's own local frame
            (the mission frame only for the built-in SITL), and the monotonic time it came; None
            before one.
    """

    last_message_s: float
    mode: str | None
    armed: bool | None
    local_enu_m: tuple[tuple[float, float, float], float] | None = None


def mode_name(custom_mode: int) -> str:
    """The Copter mode's name for a HEARTBEAT ``custom_mode`` (``"mode 7"`` for one the SITL lacks)."""
    try:
        return CopterMode(custom_mode).name
    except ValueError:
        return f"mode {custom_mode}"


class LinkWatch:
    """The tap (a :class:`gcs.agents.agent.VehicleTap`): :meth:`status` is each vehicle's link status."""

    def __init__(self, clock_s: Callable[[], float] = time.monotonic) -> None:
        self._clock_s = clock_s
        self._last: dict[int, float] = {}
        self._heartbeat: dict[int, tuple[str, bool]] = {}
        self._local: dict[int, tuple[tuple[float, float, float], float]] = {}

    def attach(self, sysid: int, link: VehicleLink) -> None:
        """Nothing to send: the watch only reads."""

    def received(self, sysid: int, message: Received) -> None:
        """Note the time, and the mode and armed bit of a HEARTBEAT."""
        now_s = self._last[sysid] = self._clock_s()
        message_id = message.get_msgId()
        if message_id == _LOCAL_POSITION_ID:
            local = message if hasattr(message, "x") else decode_frame(message.get_msgbuf())
            if local is not None:
                self._local[sysid] = ((local.x, local.y, local.z), now_s)  # NED: converted when read
            return
        if message_id != _HEARTBEAT_ID:
            return
        heartbeat = message if hasattr(message, "custom_mode") else decode_frame(message.get_msgbuf())
        if heartbeat is not None:
            armed = bool(heartbeat.base_mode & _ARMED_BIT)
            self._heartbeat[sysid] = (mode_name(heartbeat.custom_mode), armed)

    def status(self, sysid: int) -> LinkStatus | None:
        """The vehicle's link status, or None when nothing came from it yet."""
        last = self._last.get(sysid)
        if last is None:
            return None
        mode, armed = self._heartbeat.get(sysid, (None, None))
        local = self._local.get(sysid)
        if local is not None:
            east, north, up = (float(c) for c in ned_to_enu(local[0]))
            local = ((east, north, up), local[1])
        return LinkStatus(last, mode, armed, local)

    def now_s(self) -> float:
        """The watch's clock, to turn :attr:`LinkStatus.last_message_s` into an age."""
        return self._clock_s()
