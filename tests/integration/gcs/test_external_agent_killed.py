"""An external agent killed mid-flight (``--agents external``): the shape of an agents container
that dies, on loopback (real zenoh, a real ``swarm-gcs sitl`` process, real agent processes).

The compose mission's diamond with one agent process per group of vehicles; vehicle 3's process
(F2's agent, alone) gets SIGKILL once its vehicle has climbed. What must follow, as
docs/RESILIENCE.md says: the three survivors (3 of 4, a majority) elect, repair and fly on to the
goal; the run notices the loss (the loss epoch, and the agent that left the channel without a
report) and its verdict says so in one line each, with no traceback; and vehicle 3, whose agent
nobody replaces, is landed by its own autopilot's setpoint-loss failsafe. The last is measured
from vehicle 3's own telemetry, read by a second MAVLink client on its SITL port for the whole
flight (the supervisor has no link to the vehicles in this mode, and the killed agent's tlog ends
at the kill).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from gcs.run.supervisor import free_tcp_port
from protocols.mavlink_dialect import mavutil
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID, CopterMode
from tests.integration.gcs.test_external_agents import (
    _RUN_TIMEOUT_S,
    _agent,
    _external_supervisor,
    _mission,
    _sitl,
    _wait_listening,
)
from tests.integration.service.conftest import free_port_block

pytestmark = pytest.mark.integration

_KILLED = 3  # F2: a follower, so the swarm keeps its leader and 3 of 4 fly on
_KILL_ABOVE_M = 2.5  # airborne, near the mission's 3 m


@dataclass
class _Telemetry:
    """What vehicle ``_KILLED`` said on its own link, stamped with its boot time (simulated s)."""

    texts: list[tuple[float, str]] = field(default_factory=list)
    modes: list[tuple[float, int, bool]] = field(default_factory=list)  # (t, custom mode, armed)
    altitudes: list[tuple[float, float]] = field(default_factory=list)  # (t, relative altitude m)
    killed_at_s: float | None = None


def _listen(link: object, seen: _Telemetry, agent: subprocess.Popen, stop: threading.Event) -> None:
    """Record the vehicle's telemetry; kill its agent once the vehicle is above ``_KILL_ABOVE_M``."""
    t_s = 0.0
    while not stop.is_set():
        message = link.recv_match(blocking=True, timeout=0.2)  # type: ignore[attr-defined]
        if message is None:
            continue
        kind = message.get_type()
        if kind == "GLOBAL_POSITION_INT":
            t_s = message.time_boot_ms / 1000
            seen.altitudes.append((t_s, message.relative_alt / 1000))
            if seen.killed_at_s is None and message.relative_alt / 1000 > _KILL_ABOVE_M:
                os.kill(agent.pid, signal.SIGKILL)
                seen.killed_at_s = t_s
        elif kind == "HEARTBEAT":
            armed = bool(message.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            seen.modes.append((t_s, message.custom_mode, armed))
        elif kind == "STATUSTEXT":
            seen.texts.append((t_s, message.text))


def _wait(condition: Callable[[], bool], timeout_s: float) -> bool:
    """Whether ``condition`` came true within ``timeout_s`` (polling another thread's record)."""
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.05)
    return condition()


def _ended(process: subprocess.Popen) -> tuple[str, str]:
    """Its output once it has ended (killed if it outlives the run by a minute: the assertions on
    the run's own verdict, which say why, come first)."""
    try:
        return process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.communicate()


def test_a_killed_external_agent_is_noticed_the_swarm_flies_on_and_its_vehicle_lands(tmp_path: Path) -> None:
    base = free_port_block(4)
    mission, endpoint = _mission(tmp_path, base, free_tcp_port())
    supervisor = _external_supervisor(mission, tmp_path / "run")
    agents: list[subprocess.Popen] = []
    seen, stop = _Telemetry(), threading.Event()
    try:
        _wait_listening(endpoint, supervisor)
        with _sitl(base):
            link = mavutil.mavlink_connection(
                f"tcp:127.0.0.1:{base + 10 * (_KILLED - 1)}",
                source_system=GCS_SYSTEM_ID,
                source_component=GCS_COMPONENT_ID,
                autoreconnect=False,
            )
            groups = [(1, 2), (_KILLED,), (4,)]
            agents = [_agent(mission, group, endpoint, tmp_path / f"agents-{group[0]}") for group in groups]
            listener = threading.Thread(target=_listen, args=(link, seen, agents[1], stop), daemon=True)
            listener.start()
            stdout, stderr = supervisor.communicate(timeout=_RUN_TIMEOUT_S)
            ended = [_ended(agent) for agent in agents]
            # The vehicle's failsafe runs on the simulator's clock, which moves on without the swarm.
            touchdown = _wait(lambda: any(t == "Disarmed" for _, t in seen.texts), timeout_s=60)
            stop.set()
            listener.join(5)
            link.close()
    finally:
        stop.set()
        for process in (supervisor, *agents):
            if process.poll() is None:
                process.kill()
            process.communicate()  # reaps it and closes its pipes, whatever ended the test

    assert "Traceback" not in stderr, stderr
    assert seen.killed_at_s is not None, ("vehicle 3 never climbed above 2.5 m", stderr)
    assert agents[1].returncode == -signal.SIGKILL
    assert [a.returncode for a in (agents[0], agents[2])] == [0, 0], ended
    # The run's verdict: failed (a run that lost a vehicle is never ok), one line per reason.
    assert supervisor.returncode == 1, (stdout, stderr)
    reasons = [line for line in stderr.splitlines() if line.startswith("swarm-gcs run: ")]
    assert any("vehicle loss: vehicle 3" in line and "flew on" in line for line in reasons), reasons
    assert any("vehicle 3: its agent left the zenoh channel without reporting" in line for line in reasons), (
        reasons
    )
    # The survivors flew on to the goal and landed there (from their tlogs: metrics.json).
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert sorted(metrics["vehicles"]) == [1, 2, 4]  # vehicle 3's tlog stays where its agent wrote it
    assert {sysid: o["status"] for sysid, o in metrics["agents"].items()} == {
        "1": "landed",
        "2": "landed",
        "4": "landed",
    }
    assert metrics["goal"]["leader"] == 1 and metrics["goal"]["error_m"] < 0.3, metrics["goal"]
    assert metrics["collisions"]["count"] == 0
    # Vehicle 3: its own autopilot's failsafe landed it (hold, then LAND, then touchdown, disarmed).
    assert touchdown, seen.texts[-5:]
    after_kill = [text for t, text in seen.texts if t >= seen.killed_at_s]
    assert after_kill[:3] == [
        "Failsafe: setpoints lost, holding",
        "Failsafe: no setpoints, landing",
        "Mode LAND",
    ], after_kill
    assert after_kill.index("Landed") < after_kill.index("Disarmed")
    assert seen.modes[-1][1:] == (CopterMode.LAND, False)
    assert seen.altitudes[-1][1] < 0.2
