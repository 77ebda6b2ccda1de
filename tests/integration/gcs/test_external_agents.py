"""``swarm-gcs run --agents external``: the supervisor starts no agents and flies the mission with
``swarm-gcs agent`` processes started beside it, as separate containers would (real zenoh on
loopback, a real ``swarm-gcs sitl`` process for the vehicles, as the compose file's ``sitl``).

The compose file's mission (paper scenario 1's diamond on a short flight) flown with two agent
processes of two vehicles each is ok and its metrics are byte for byte those of the same mission
flown with ``--agents threads`` (lockstep is deterministic whoever hosts the agents); a run whose
agents for two vehicles never start fails naming them, and lands the agents that did start.
"""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from gcs.run.supervisor import free_tcp_port
from tests.integration.service.conftest import free_port_block

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[3]
MISSION = ROOT / "docker" / "missions" / "compose-diamond.yaml"
WORLD = ROOT / "docker" / "compose-world.json"
_CLI = [sys.executable, "-m", "gcs.cli"]
_RUN_TIMEOUT_S = 240


@contextlib.contextmanager
def _sitl(base: int) -> Iterator[None]:
    """A ``swarm-gcs sitl`` of the compose mission's four vehicles on loopback from TCP port ``base``."""
    argv = ["sitl", "--count", "4", "--world", str(WORLD), "--clock", "lockstep", "--bind", "127.0.0.1"]
    process = subprocess.Popen(
        [*_CLI, *argv, "--tcp-base-port", str(base)], stdout=subprocess.PIPE, text=True
    )
    assert process.stdout is not None
    try:
        lines = [process.stdout.readline() for _ in range(5)]
        assert lines[-1].strip() == "ready", lines
        yield
    finally:
        process.terminate()
        process.wait(10)
        process.stdout.close()


def _mission(
    directory: Path, base: int, zenoh_port: int, readiness_timeout_s: float | None = None
) -> tuple[Path, str]:
    """The compose mission on this machine: the SITL's ports, and a zenoh endpoint to join
    (``readiness_timeout_s``: the preflight's bound, when a test waits it out; else the mission's)."""
    document = yaml.safe_load(MISSION.read_text())
    for i, vehicle in enumerate(document["vehicles"]):
        vehicle["connection"] = f"tcp:127.0.0.1:{base + 10 * i}"
    endpoint = f"tcp/127.0.0.1:{zenoh_port}"
    document["zenoh"] = {"listen": [endpoint]}
    if readiness_timeout_s is not None:
        document["autopilot"]["readiness_timeout_s"] = readiness_timeout_s
    path = directory / "mission.yaml"
    path.write_text(yaml.safe_dump(document))
    return path, endpoint


def _agent(mission: Path, sysids: tuple[int, ...], endpoint: str, out: Path) -> subprocess.Popen:
    vehicles = [argument for sysid in sysids for argument in ("--vehicle", str(sysid))]
    # A preflight timeout longer than the supervisor's: it decides, then tells them to land.
    options = ["--zenoh-connect", endpoint, "--out", str(out), "--preflight-timeout", "120"]
    return subprocess.Popen(
        [*_CLI, "agent", str(mission), *vehicles, *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _external_supervisor(mission: Path, out: Path) -> subprocess.Popen:
    """``swarm-gcs run MISSION --agents external --out OUT``, its output piped."""
    return subprocess.Popen(
        [*_CLI, "run", str(mission), "--agents", "external", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_listening(endpoint: str, supervisor: subprocess.Popen) -> None:
    """Wait until the supervisor listens on its zenoh endpoint (agents started before it would
    retry their connection on zenoh's back-off, and the start step would come later than in the
    threads run: the same flight, shifted in time)."""
    port = int(endpoint.rsplit(":", 1)[1])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and supervisor.poll() is None:
        with socket.socket() as probe:
            if probe.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)  # polling another process's listener


def _external_run(
    directory: Path, groups: list[tuple[int, ...]], readiness_timeout_s: float | None = None
) -> tuple:
    """The supervisor with ``--agents external``, then the simulator and one agent process per group.

    In that order: the supervisor needs no vehicle, and the simulator's clock runs in real time
    until the agents take control, so the agents start as soon after it as in the threads run (the
    supervisor then picks the same start step, and the flights are the same, not shifted in time).
    Returns the supervisor's exit status and output, and the agents' statuses and outputs.
    """
    base = free_port_block(4)
    mission, endpoint = _mission(directory, base, free_tcp_port(), readiness_timeout_s)
    supervisor = _external_supervisor(mission, directory / "run")
    agents: list[subprocess.Popen] = []
    try:
        _wait_listening(endpoint, supervisor)
        with _sitl(base):
            # Each agent process writes its tlogs in a directory of its own (as an agents container
            # does on the shared volume); the supervisor moves them into the run directory.
            agents = [_agent(mission, group, endpoint, directory / f"agents-{group[0]}") for group in groups]
            ran = supervisor.communicate(timeout=_RUN_TIMEOUT_S)
            ended = [agent.communicate(timeout=60) for agent in agents]
    finally:
        for process in (supervisor, *agents):
            if process.poll() is None:
                process.kill()
                process.communicate()
    return supervisor.returncode, ran, [a.returncode for a in agents], ended


def test_an_external_run_flies_as_the_threads_run(tmp_path: Path) -> None:
    code, (stdout, stderr), agent_codes, ended = _external_run(tmp_path, [(1, 2), (3, 4)])
    assert code == 0, (stdout, stderr, ended)
    assert stdout.startswith("ok:"), stdout
    assert agent_codes == [0, 0], ended
    external = tmp_path / "run"
    assert sorted(p.name for p in external.glob("*.tlog")) == [f"vehicle-{s}.tlog" for s in (1, 2, 3, 4)]
    assert not list(tmp_path.glob("agents-*/*.tlog"))  # moved, not copied

    # The same mission with the agents as threads of the supervisor, against a fresh simulator.
    threads_dir = tmp_path / "threads"
    threads_dir.mkdir()
    base = free_port_block(4)
    threads_mission, _ = _mission(threads_dir, base, free_tcp_port())
    with _sitl(base):
        threads = subprocess.run(
            [*_CLI, "run", str(threads_mission), "--out", str(threads_dir / "run")],
            capture_output=True,
            text=True,
            timeout=_RUN_TIMEOUT_S,
            check=False,
        )
    assert threads.returncode == 0, threads.stderr
    ours, theirs = (
        (external / "metrics.json").read_bytes(),
        (threads_dir / "run" / "metrics.json").read_bytes(),
    )
    shift = _start_s(external) - _start_s(threads_dir / "run")
    if shift == 0:
        assert ours == theirs
    else:  # a loaded host made one swarm ready after the nominal start: the same flight, later
        _assert_shifted(json.loads(ours), json.loads(theirs), shift)


def _start_s(run_dir: Path) -> float:
    """The start step of a run (its first epoch's), seconds."""
    first = json.loads((run_dir / "epochs.jsonl").read_text().splitlines()[0])
    return first["time_us"] / 1e6


def _assert_shifted(ours: object, theirs: object, shift_s: float, path: str = "") -> None:
    """Equal metrics but for their times of day, later by ``shift_s`` (and the tlog's length)."""
    if isinstance(ours, dict) and isinstance(theirs, dict):
        assert set(ours) == set(theirs), path
        for key in ours:
            _assert_shifted(ours[key], theirs[key], shift_s, f"{path}/{key}")
    elif isinstance(ours, list) and isinstance(theirs, list):
        assert len(ours) == len(theirs), path
        for index, (mine, other) in enumerate(zip(ours, theirs, strict=True)):
            _assert_shifted(mine, other, shift_s, f"{path}[{index}]")
    elif ours != theirs and path != "/duration_s":  # duration: from the link's opening, not the start
        assert path.endswith("_s") and isinstance(ours, float) and isinstance(theirs, float), (
            path,
            ours,
            theirs,
        )
        assert ours - theirs == pytest.approx(shift_s, abs=0.006), (path, ours, theirs)


def test_vehicles_whose_agents_never_appear_are_named(tmp_path: Path) -> None:
    # A short preflight bound, which this test waits out (a flight's own runs keep the mission's:
    # 5 s left a loaded host's agents missing their start).
    code, (stdout, stderr), agent_codes, ended = _external_run(tmp_path, [(1, 2)], readiness_timeout_s=5)
    assert code == 1, (stdout, stderr)
    reasons = [line for line in stderr.splitlines() if line.startswith("swarm-gcs run: ")]
    assert len(reasons) == 1, stderr
    assert "vehicles [3, 4] never appeared on the zenoh channel" in reasons[0]
    # The agents that did start were told to land: they ended with the run, not at their own timeout.
    assert agent_codes == [1], ended
