"""Agents in a few processes (``--agents groups[:K]``): the split, the ``swarm-gcs agent`` lines, faults."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.agents.runner import AgentsMode
from gcs.run.supervisor import Supervisor
from protocols.errors import UserError
from tests.scenarios.conftest import MISSIONS, edited_mission, refused_endpoint, s1_with_f3_unreachable

S1 = MISSIONS / "paper-s1-diamond.yaml"


def _agent(*options: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", "agent", str(S1), *options],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def test_agents_mode_accepts_the_three_kinds_and_rejects_anything_else() -> None:
    assert AgentsMode.parse("threads") == AgentsMode("threads")
    assert AgentsMode.parse("processes") == AgentsMode("processes")
    assert AgentsMode.parse("groups") == AgentsMode("groups")
    assert AgentsMode.parse("groups:3") == AgentsMode("groups", 3)
    for bad in ("group", "groups:", "groups:0", "groups:-1", "groups:two", "threads:2", "Threads"):
        with pytest.raises(UserError, match=rf"--agents must be .* not '{bad}'"):
            AgentsMode.parse(bad)


def test_groups_are_contiguous_blocks_of_system_ids_at_most_one_per_vehicle(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    sysids = [5, 1, 7, 2, 3, 4, 6]
    assert AgentsMode("groups", 3).vehicle_groups(sysids) == [(1, 2, 3), (4, 5), (6, 7)]
    assert AgentsMode("groups", 9).vehicle_groups([2, 1]) == [(1,), (2,)]
    assert AgentsMode("processes").vehicle_groups([2, 1]) == [(1,), (2,)]
    assert AgentsMode("threads").vehicle_groups(sysids) == []
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert AgentsMode("groups").vehicle_groups(sysids) == [(1, 2, 3, 4), (5, 6, 7)]


@pytest.mark.integration
def test_agent_process_prints_one_error_line_per_vehicle_that_fails_preflight() -> None:
    refused = [refused_endpoint(), refused_endpoint()]
    done = _agent("--vehicle", "2", "--connection", refused[0], "--vehicle", "4", "--connection", refused[1])
    assert done.returncode == 2, done.stderr
    records = {record["sysid"]: record for record in map(json.loads, done.stdout.splitlines())}
    assert sorted(records) == [2, 4]
    assert "vehicle 2 (F1)" in records[2]["error"] and refused[0] in records[2]["error"]
    assert "vehicle 4 (F3)" in records[4]["error"] and refused[1] in records[4]["error"]


@pytest.mark.integration
def test_agent_process_rejects_connections_that_do_not_pair_with_vehicles_in_one_line() -> None:
    done = _agent("--vehicle", "1", "--vehicle", "2", "--connection", refused_endpoint())
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        "swarm-gcs agent: error: --connection given 1 times for 2 vehicles: give one per --vehicle, "
        "in the same order, or none."
    ]


@pytest.mark.integration
@pytest.mark.scenario
def test_group_preflight_failure_names_the_vehicle_while_its_group_mates_wait(tmp_path: Path) -> None:
    endpoint = refused_endpoint()
    mission = s1_with_f3_unreachable(tmp_path / "absent.yaml", endpoint)
    # Vehicle 3 shares the process and would wait for the start until its timeout: the failure is
    # only named (rather than "did not finish preflight") if its line is read while the process lives.
    with pytest.raises(UserError, match=rf"preflight failed: vehicle 4 \(F3\): cannot open .*{endpoint}"):
        Supervisor(mission, tmp_path / "run", agents="groups:2").run()


@pytest.mark.integration
@pytest.mark.scenario
def test_killed_group_process_loses_all_its_vehicles_and_the_rest_land(tmp_path: Path) -> None:
    killed: list[int] = []
    supervisor: Supervisor | None = None

    def kill_group_of_f2_once_airborne(sim_t_s: float) -> None:
        assert supervisor is not None and supervisor.runner is not None
        if sim_t_s > 12.0 and not killed:
            pids = supervisor.runner.pids()
            assert pids[3] == pids[4] != pids[1] == pids[2]
            os.kill(pids[3], signal.SIGKILL)
            killed.append(pids[3])

    def land_on_loss(document: dict) -> None:  # flying on is tests/scenarios/test_vehicle_loss.py
        document["safety"]["on_vehicle_loss"] = "land"

    mission = edited_mission("paper-s1-diamond", tmp_path / "land.yaml", land_on_loss)
    supervisor = Supervisor(
        mission, tmp_path / "run", agents="groups:2", on_progress=kill_group_of_f2_once_airborne
    )
    result = supervisor.run()
    assert killed
    assert not result.ok
    for sysid in (3, 4):
        assert sysid not in result.outcomes
        assert f"vehicle {sysid}: its agent process ended: exit status -9" in result.reasons
    for sysid in (1, 2):
        outcome = result.outcomes[sysid]
        assert outcome.status == "neighbour_lost", outcome
        assert {3, 4} & set(outcome.lost), outcome
        assert outcome.landed, outcome
