"""Faults of a mission run: a vehicle that never appears, one lost in flight, an invalid mission file."""

from __future__ import annotations

import os
import signal
import socket
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.supervisor import Supervisor
from protocols.errors import UserError
from tests.scenarios.conftest import MISSIONS, edited_mission

pytestmark = [pytest.mark.scenario, pytest.mark.integration]


def _refused_endpoint() -> str:
    with socket.socket() as unused:  # bound, never listening: connections are refused
        unused.bind(("127.0.0.1", 0))
        return f"tcp:127.0.0.1:{unused.getsockname()[1]}"


def test_vehicle_that_never_appears_fails_preflight_naming_it(tmp_path: Path) -> None:
    endpoint = _refused_endpoint()

    def unreachable_f3(document: dict) -> None:
        document["vehicles"][3]["connection"] = endpoint
        document["vehicles"][3]["model"] = {"mass_kg": 0.26, "max_thrust_n": 7.7}

    mission = edited_mission("paper-s1-diamond", tmp_path / "absent.yaml", unreachable_f3)
    with pytest.raises(UserError, match=rf"preflight failed: vehicle 4 \(F3\): cannot open .*{endpoint}"):
        Supervisor(mission, tmp_path / "run").run()


def test_invalid_mission_never_starts_anything(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def typo(document: dict) -> None:
        document["reference"]["goal_mm"] = document["reference"].pop("goal_m")

    mission = edited_mission("paper-s1-diamond", tmp_path / "bad.yaml", typo)
    out_dir = tmp_path / "run"
    assert main(["run", str(mission), "--out", str(out_dir)]) == 2
    assert "goal_mm" in capsys.readouterr().err
    assert not out_dir.exists()


def test_vehicle_lost_in_flight_is_reported_and_the_rest_land(tmp_path: Path) -> None:
    killed: list[int] = []
    supervisor: Supervisor | None = None

    def kill_f2_once_airborne(sim_t_s: float) -> None:
        assert supervisor is not None and supervisor.runner is not None
        if sim_t_s > 12.0 and not killed:
            pid = supervisor.runner.pids()[3]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    supervisor = Supervisor(
        MISSIONS / "paper-s1-diamond.yaml",
        tmp_path / "run",
        agents="processes",
        on_progress=kill_f2_once_airborne,
    )
    result = supervisor.run()
    assert killed
    assert not result.ok
    assert any("vehicle 3" in reason and "lost" in reason for reason in result.reasons), result.reasons
    survivors = {sysid: result.outcomes[sysid] for sysid in (1, 2, 4)}
    for outcome in survivors.values():
        assert outcome.status == "neighbour_lost", outcome
        assert 3 in outcome.lost
        assert outcome.landed, outcome
