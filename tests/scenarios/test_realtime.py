"""Scenario 1 on the real-time clock, the way the GCS flies real autopilots: paced by the wall clock,
through two pauses of the whole run.

Nothing waits for anyone here: the simulator steps at twice real time whether or not the agents
have answered, and each agent uses its neighbours' latest states with their age checked. So the
run does not replay exactly; it is judged by bounds with room for a loaded machine's jitter
(lockstep's S1 test holds the tight ones).

``swarm-gcs run`` flies as a user starts it, in its own process group, and twice in cruise every
process of it (the supervisor with its agents, and the SITL in its own group) is stopped for 0.6 s
of wall time, as a host's pause stops everything at once (a VM snapshot; the soak met one). Every
state and sample is then 1.2 s of swarm clock old when the agents resume; before the agents counted
only the time they watched (:mod:`gcs.core.stalls`) every one of them found every other lost and the
swarm landed.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.results.run_info import read_run_info
from protocols.mavlink_dialect import mavutil
from tests.scenarios.conftest import edited_mission

pytestmark = [pytest.mark.scenario, pytest.mark.integration, pytest.mark.timeout(300)]

SPEED_UP = 2.0
PAUSE_S = 0.6  # wall time: 1.2 s of swarm clock, three times vehicle_loss_s
PAUSES_AFTER_TAKEOFF_S = (6.0, 12.0)  # wall time: in cruise (the climb takes about 5 s of it)


def _realtime(document: dict) -> None:
    document["timing"]["clock"] = "realtime"
    document["timing"]["speed_up"] = SPEED_UP
    # The default 0.4 s of swarm clock is 0.2 s of wall time at twice real time: twice as strict as a
    # real flight's (a 0.2 s stall of a loaded CI host lost a healthy vehicle). 0.8 s keeps the
    # real-time default's 0.4 s of wall time.
    document["safety"]["vehicle_loss_s"] = 0.8
    document["outputs"]["plots"] = False


def _wait_for_takeoff(run: subprocess.Popen[bytes], timeline: Path, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while '"phase": "takeoff"' not in (timeline.read_text() if timeline.exists() else ""):
        assert run.poll() is None, f"swarm-gcs run ended before take-off (exit {run.returncode})"
        assert time.monotonic() < deadline, "no take-off within the timeout"
        time.sleep(0.05)


def _process_groups(run: subprocess.Popen[bytes]) -> set[int]:
    """The run's process group and its children's (the SITL runs in a session of its own)."""
    groups = {run.pid}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # the process ended meanwhile
            continue
        if int(fields[1]) == run.pid:  # the parent's pid; fields[2] is the process group
            groups.add(int(fields[2]))
    return groups


def _pause(groups: set[int]) -> None:
    """Stop every process of the run for PAUSE_S, then let them go on (as a host's pause would)."""
    for group in groups:
        os.killpg(group, signal.SIGSTOP)
    try:
        time.sleep(PAUSE_S)
    finally:
        for group in groups:
            os.killpg(group, signal.SIGCONT)


def _arrival_gaps_s(run_dir: Path, sysid: int) -> list[tuple[float, float]]:
    """(swarm time, length) of each gap over 0.3 s between LOCAL_POSITION_NED arrivals in a tlog."""
    info = read_run_info(run_dir)
    assert info.tlog_minus_swarm_us is not None
    log = mavutil.mavlink_connection(str(run_dir / f"vehicle-{sysid}.tlog"))
    gaps, last_s = [], None
    while (message := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        swarm_s = (message._timestamp * 1e6 - info.tlog_minus_swarm_us) * info.swarm_rate / 1e6
        if last_s is not None and swarm_s - last_s > 0.3:
            gaps.append((last_s, swarm_s - last_s))
        last_s = swarm_s
    log.close()
    return gaps


def test_s1_on_the_realtime_clock_flies_through_two_pauses_of_the_whole_host(tmp_path: Path) -> None:
    mission = edited_mission("paper-s1-diamond", tmp_path / "s1-realtime.yaml", _realtime)
    out = tmp_path / "run"
    command = [sys.executable, "-m", "gcs.cli", "run", str(mission), "--out", str(out)]
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        _wait_for_takeoff(run, out / "epochs.jsonl")
        took_off = time.monotonic()
        groups = _process_groups(run)
        assert len(groups) == 2, f"the run and its SITL: {groups}"
        for after_s in PAUSES_AFTER_TAKEOFF_S:
            time.sleep(max(0.0, took_off + after_s - time.monotonic()))
            if run.poll() is not None:
                pytest.fail(f"the run ended before its pauses: {run.communicate()[0].decode()}")
            _pause(groups)
        printed = run.communicate(timeout=240)[0].decode()
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    assert run.returncode == 0, printed
    assert printed.startswith("ok: "), printed
    # Paced by the wall clock: the flight cannot have run much faster than the asked speed-up.
    paced = re.search(r"\(([\d.]+) s simulated in ([\d.]+) s", printed)
    assert paced is not None, printed
    assert float(paced[1]) / float(paced[2]) <= SPEED_UP * 1.25

    # The pauses hit the flight: each vehicle's telemetry stopped twice for about 1.2 s of swarm clock.
    timeline = [json.loads(line) for line in (out / "epochs.jsonl").read_text().splitlines()]
    phases = {r["phase"]: r["time_us"] / 1e6 for r in timeline if "phase" in r}
    for sysid in (1, 2, 3, 4):
        gaps = _arrival_gaps_s(out, sysid)  # a loaded host may add short ones of its own
        paused = [(t, gap) for t, gap in gaps if gap >= 0.8]
        assert len(paused) == 2, (sysid, gaps)
        assert all(phases["takeoff"] < t < phases["land"] for t, _ in paused), (sysid, gaps)

    metrics = json.loads((out / "metrics.json").read_text())
    assert {a["status"] for a in metrics["agents"].values()} == {"landed"}
    assert len(metrics["epochs"]) == 1, "a loss epoch: a healthy vehicle was taken for lost"
    assert metrics["formation"]["converged"]
    assert metrics["formation"]["convergence_after_liftoff_s"] <= 5.0
    assert metrics["formation"]["steady_state_rms_m"] <= 0.05
    assert metrics["collisions"]["count"] == 0
    assert metrics["goal"]["error_m"] <= 0.2
