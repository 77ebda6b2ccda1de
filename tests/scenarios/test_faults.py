"""Faults of a mission run: a vehicle that never appears, one lost in flight with
``safety.on_vehicle_loss: land`` (the rest land; flying on is ``test_vehicle_loss.py``), an invalid
mission file."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from gcs.cli.main import main
from gcs.results.telemetry import read_tlog
from gcs.run.supervisor import Supervisor
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_profile import CopterMode
from tests.scenarios.conftest import edited_mission, refused_endpoint, s1_with_f3_unreachable

pytestmark = [pytest.mark.scenario, pytest.mark.integration]


def test_vehicle_that_never_appears_fails_preflight_naming_it(tmp_path: Path) -> None:
    endpoint = refused_endpoint()
    mission = s1_with_f3_unreachable(tmp_path / "absent.yaml", endpoint)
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


def test_vehicle_that_goes_silent_in_flight_is_reported_and_the_rest_land(tmp_path: Path) -> None:
    def f2_radio_dies_at_15_s(document: dict) -> None:
        document["faults"] = [{"vehicle": "F2", "silent_at_s": 15.0}]
        document["outputs"]["plots"] = False
        document["safety"]["on_vehicle_loss"] = "land"

    mission = edited_mission("paper-s1-diamond", tmp_path / "silent.yaml", f2_radio_dies_at_15_s)
    result = Supervisor(mission, tmp_path / "run").run()
    assert not result.ok
    silent = result.outcomes[3]
    assert silent.status == "link_lost", silent
    assert "vehicle 3 (F2) sent nothing for 10 s" in silent.reason
    for sysid in (1, 2, 4):
        outcome = result.outcomes[sysid]
        assert outcome.status == "neighbour_lost", outcome
        assert 3 in outcome.lost
        assert outcome.landed, outcome
    # Its tlog stops where its radio died; the others' go on to their landing.
    assert read_tlog(result.out_dir / "vehicle-3.tlog").t_s[-1] < 15.0
    assert min(read_tlog(result.out_dir / f"vehicle-{i}.tlog").t_s[-1] for i in (1, 2, 4)) > 15.0
    assert result.metrics["collisions"]["count"] == 0


def test_agent_killed_in_flight_is_reported_and_the_rest_land(tmp_path: Path) -> None:
    killed: list[int] = []
    supervisor: Supervisor | None = None

    def kill_f2_once_airborne(sim_t_s: float) -> None:
        assert supervisor is not None and supervisor.runner is not None
        if sim_t_s > 12.0 and not killed:
            pid = supervisor.runner.pids()[3]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    def land_on_loss(document: dict) -> None:
        document["safety"]["on_vehicle_loss"] = "land"

    supervisor = Supervisor(
        edited_mission("paper-s1-diamond", tmp_path / "land.yaml", land_on_loss),
        tmp_path / "run",
        agents="processes",
        on_progress=kill_f2_once_airborne,
    )
    result = supervisor.run()
    assert killed
    assert not result.ok
    # Its process died without a word: the reason says so (and what its log last said), never "lost".
    assert any("vehicle 3: its agent process ended" in reason for reason in result.reasons), result.reasons
    survivors = {sysid: result.outcomes[sysid] for sysid in (1, 2, 4)}
    for outcome in survivors.values():
        assert outcome.status == "neighbour_lost", outcome
        assert 3 in outcome.lost
        assert outcome.landed, outcome


def test_pilot_taking_a_vehicle_out_of_guided_is_reported_and_the_rest_land(tmp_path: Path) -> None:
    """A second ground station switches F2 to LOITER in flight: F2 is out of the formation at its
    next heartbeat (the GCS stops streaming to it and does not land it: it is the pilot's now), its
    neighbours see its state without OFFBOARD and land, and the run fails naming the mode."""
    pilot: list[mavutil.mavfile] = []
    supervisor: Supervisor | None = None

    def loiter_f2_once_airborne(sim_t_s: float) -> None:
        assert supervisor is not None
        if sim_t_s > 12.0 and not pilot:
            link = mavutil.mavlink_connection(
                supervisor.connections[3], source_system=254, source_component=190
            )
            link.mav.command_long_send(
                3, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, float(CopterMode.LOITER), 0, 0, 0, 0, 0
            )
            pilot.append(link)

    def no_plots(document: dict) -> None:
        document["outputs"]["plots"] = False
        document["safety"]["on_vehicle_loss"] = "land"

    mission = edited_mission("paper-s1-diamond", tmp_path / "pilot.yaml", no_plots)
    supervisor = Supervisor(mission, tmp_path / "run", on_progress=loiter_f2_once_airborne)
    try:
        result = supervisor.run()
    finally:
        for link in pilot:
            link.close()
    assert pilot and not result.ok
    out = result.outcomes[3]
    assert out.status == "out", out
    assert "vehicle 3 (F2) left GUIDED: it is in LOITER" in out.reason
    assert any("left GUIDED: it is in LOITER" in reason for reason in result.reasons), result.reasons
    for sysid in (1, 2, 4):
        outcome = result.outcomes[sysid]
        assert outcome.status == "neighbour_lost", outcome
        assert 3 in outcome.lost and "left the formation" in outcome.reason
        assert outcome.landed, outcome
    assert result.metrics["agents"]["3"]["status"] == "out"
