"""MAVLink forwarding over real UDP: a pymavlink listener on the forwarding port sees every vehicle's
HEARTBEAT and positions, each under its own system id, while a lockstep run flies; its commands
are refused (COMMAND_ACK DENIED in the vehicle's name) and change nothing."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from gcs.run.forwarding import Forwarder
from gcs.run.supervisor import RunResult, Supervisor
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink, mavutil

pytestmark = pytest.mark.integration

MISSION = Path(__file__).parent / "missions" / "short-diamond.yaml"
SYSIDS = (1, 2, 3, 4)


def test_listener_sees_the_whole_swarm_and_its_commands_are_refused(tmp_path: Path) -> None:
    listener = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255)
    port = listener.port.getsockname()[1]
    heartbeats: set[int] = set()
    highest_m: dict[int, float] = {}
    acks: list[tuple[int, int]] = []
    result: list[RunResult] = []
    with Forwarder([f"udpout:127.0.0.1:{port}"]) as forwarder:
        supervisor = Supervisor(MISSION, tmp_path / "run", taps=(forwarder,))
        flight = threading.Thread(target=lambda: result.append(supervisor.run()))
        flight.start()
        asked = False
        deadline = time.monotonic() + 60
        while flight.is_alive() and time.monotonic() < deadline:
            message = listener.recv_match(blocking=True, timeout=0.2)
            if message is None:
                continue
            sysid, kind = message.get_srcSystem(), message.get_type()
            if kind == "HEARTBEAT":
                heartbeats.add(sysid)
            elif kind == "GLOBAL_POSITION_INT":
                highest_m[sysid] = max(highest_m.get(sysid, 0.0), message.relative_alt / 1000)
            elif kind == "COMMAND_ACK":
                acks.append((sysid, message.result))
            if not asked and len(heartbeats) == len(SYSIDS):
                # A tool disarming vehicle 2 in flight: refused, the flight goes on.
                listener.mav.srcSystem = 255
                listener.mav.command_long_send(
                    2, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0
                )
                asked = True
        flight.join(60)
    listener.close()
    assert heartbeats == set(SYSIDS)
    assert set(highest_m) == set(SYSIDS)
    assert min(highest_m.values()) > 2.5  # every vehicle seen climbing to the mission's 3 m
    assert (2, mavlink.MAV_RESULT_DENIED) in acks
    assert forwarder.refused >= 1
    assert forwarder.passed == 0
    assert result and result[0].ok, result and result[0].reasons


def test_an_output_that_cannot_be_opened_is_one_clear_error() -> None:
    with pytest.raises(UserError, match="--mavlink-out '/dev/no-such-serial-port': cannot open it"):
        Forwarder(["/dev/no-such-serial-port"])


def test_forwarding_needs_the_agents_in_this_process(tmp_path: Path) -> None:
    with Forwarder([]) as forwarder, pytest.raises(UserError, match="--agents threads"):
        Supervisor(MISSION, tmp_path, agents="processes", taps=(forwarder,))
