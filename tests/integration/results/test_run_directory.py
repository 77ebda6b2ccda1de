"""A run directory end to end: tlogs through a real MAVLink link, metrics.json, `swarm-gcs plot`."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli.main import main
from gcs.results.logs import TlogWriter, tlog_path
from gcs.results.report import METRICS_FILENAME, RunSpec, compute_metrics, load_run, metrics_json
from gcs.results.telemetry import read_tlog
from gcs.vehicle.link import VehicleLink
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from tests.unit.gcs import results_synthetic as synthetic

pytestmark = pytest.mark.integration


def _udp_pair() -> tuple[socket.socket, int]:
    """A sender socket and a free loopback port for the link to listen on."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    return socket.socket(socket.AF_INET, socket.SOCK_DGRAM), port


def test_a_link_logs_both_directions_and_both_readers_agree(tmp_path: Path) -> None:
    sender, port = _udp_pair()
    path = tlog_path(tmp_path, 2)
    writer = TlogWriter(path)
    link = VehicleLink(f"udpin:127.0.0.1:{port}", name="vehicle 2", sink=writer.write, sent=writer.write_sent)
    vehicle = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    sent = 200
    received = 0
    try:
        # Before the vehicle's first datagram a udpin link has nobody to send to: nothing is logged.
        link.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        for k in range(sent):
            frame = mavlink.MAVLink_local_position_ned_message(20 * k, 0.01 * k, 0.0, -1.0, 0.5, 0.0, 0.0)
            sender.sendto(bytes(frame.pack(vehicle)), ("127.0.0.1", port))
            assert link.wait_readable(5.0), "the datagram never arrived"
            received += len(link.read())
            # The answer goes back to the sender (udpin answers the last peer), and into the log.
            setpoint = mavlink.MAVLink_set_attitude_target_message(20 * k, 2, 1, 0, [1, 0, 0, 0], 0, 0, 0, 0)
            link.send(setpoint)
    finally:
        link.close()
        sender.close()
        writer.close()
    assert received == sent
    log = mavutil.mavlink_connection(str(path))
    stamps, answers = [], []
    while (msg := log.recv_match(type=["LOCAL_POSITION_NED", "SET_ATTITUDE_TARGET"])) is not None:
        if msg.get_type() == "LOCAL_POSITION_NED":
            stamps.append(msg.time_boot_ms)
        else:
            assert (msg.get_srcSystem(), msg.get_srcComponent()) == (GCS_SYSTEM_ID, GCS_COMPONENT_ID)
            answers.append((msg.time_boot_ms, msg.get_seq()))
    log.close()
    # Each setpoint logged after the sample it answers, with the GCS's sequence numbers unbroken
    # (the heartbeat sent to nobody took none).
    assert answers == [(20 * k, k % 256) for k in range(sent)]
    assert writer.count == 2 * sent
    telemetry = read_tlog(path)
    assert stamps == [20 * k for k in range(sent)]
    assert telemetry.t_s.tolist() == [k / 50 for k in range(sent)]
    assert telemetry.pos_enu_m[-1].tolist() == pytest.approx([0.0, 0.01 * (sent - 1), 1.0])


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    return synthetic.write_run(
        tmp_path / "run",
        duration_s=8.0,
        events={6.0: "Crash: collided with vehicle 3", 6.5: "crashed: no mode change"},
        phases=[
            {"time_us": 0, "phase": "takeoff"},
            {"time_us": 5_000_000, "phase": "cruise"},
            {"time_us": 7_000_000, "phase": "land"},
        ],
    )


def test_metrics_json_is_the_same_bytes_every_time_and_for_copied_logs(run_dir: Path, tmp_path: Path) -> None:
    assert main(["plot", str(run_dir), "--no-figures"]) == 0
    first = (run_dir / METRICS_FILENAME).read_bytes()
    assert main(["plot", str(run_dir), "--no-figures"]) == 0
    assert (run_dir / METRICS_FILENAME).read_bytes() == first
    # Logs with other record stamps (another wall-clock day) give the same metrics: only vehicle time counts.
    copy = tmp_path / "copy"
    copy.mkdir()
    for sysid in (1, 2, 3, 4):
        log = mavutil.mavlink_connection(str(tlog_path(run_dir, sysid)))
        with TlogWriter(tlog_path(copy, sysid), clock_us=lambda: 1_900_000_000_000_000) as writer:
            while (msg := log.recv_msg()) is not None:
                writer.write(msg)
        log.close()
    (copy / "epochs.jsonl").write_bytes((run_dir / "epochs.jsonl").read_bytes())
    assert metrics_json(compute_metrics(load_run(copy, RunSpec()))) == first.decode()


def test_metrics_json_reports_the_logged_flight(run_dir: Path) -> None:
    values = json.loads(metrics_json(compute_metrics(load_run(run_dir, RunSpec(min_separation_m=1.0)))))
    assert values["schema"] == 1
    assert values["vehicles"] == [1, 2, 3, 4]
    assert values["flight_end_s"] == 7.0
    (epoch,) = values["epochs"]
    assert epoch["teams"] == {"0": [1, 2, 3, 4]}
    assert (
        synthetic.EXPECTED_CONVERGENCE_S
        < epoch["convergence_time_s"]
        <= synthetic.EXPECTED_CONVERGENCE_S + 0.02
    )
    assert values["formation"]["converged"] is True
    peak_from_cruise = synthetic.E0_M * math.exp(-5.0 / synthetic.TAU_S)
    assert values["formation"]["cruise_peak_m"] == pytest.approx(peak_from_cruise, abs=1e-6)
    assert values["switches"] == []
    assert values["collisions"]["count"] == 4  # every synthetic vehicle reports the crash once
    assert [e["sysid"] for e in values["collisions"]["events"]] == [1, 2, 3, 4]
    assert values["collisions"]["events"][0]["t_s"] == 6.0
    # Closest: vehicle 2 at t = 0, at (−2, −2) + (1, 0) from the leader.
    assert values["separation"]["min_m"] == pytest.approx(5**0.5, abs=1e-5)
    assert values["separation"]["pair"] == [1, 2]
    assert epoch["min_separation_m"] == values["separation"]["min_m"]
    assert values["separation"]["t_s"] == 0.0
    assert values["separation"]["required_m"] == 1.0
    assert values["obstacles"] is None
    assert values["goal"] is None
    # 4 rotors at half speed: u1 = T_max/4 · 4 · 0.25 = T_max/4, for 8 s.
    assert values["energy"]["per_vehicle_n_s"]["2"] == pytest.approx(synthetic.MAX_THRUST_N / 4 * 8.0)


def test_plot_command_writes_figures_and_prints_them(run_dir: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "plot", str(run_dir)], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    printed = [Path(line) for line in result.stdout.splitlines()]
    assert [p.name for p in printed] == ["metrics.json", "trajectories_3d.png", "formation_errors.png"]
    assert all(p.stat().st_size > 0 for p in printed)


@pytest.mark.parametrize("make", ["missing", "empty", "bad-timeline"])
def test_plot_of_a_bad_directory_is_a_one_line_error(tmp_path: Path, make: str, capsys) -> None:
    directory = tmp_path / "run"
    if make == "empty":
        directory.mkdir()
    if make == "bad-timeline":
        synthetic.write_run(directory, duration_s=0.2)
        (directory / "epochs.jsonl").write_text('{"time_us": 0, "epoch": 0}\n', encoding="utf-8")
    assert main(["plot", str(directory)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert str(directory) in err
    assert "Traceback" not in err


def test_mavlogdump_reads_our_tlogs(run_dir: Path) -> None:
    """pymavlink's own log tool (what MAVProxy users reach for) reads every record."""
    tool = Path(sys.executable).parent / "mavlogdump.py"
    result = subprocess.run(
        [sys.executable, str(tool), "--types", "LOCAL_POSITION_NED", str(tlog_path(run_dir, 3))],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == 8 * synthetic.RATE_HZ + 1
    assert "time_boot_ms : 8000" in lines[-1]


def test_metrics_of_logs_without_telemetry_are_all_undefined_not_errors(tmp_path: Path) -> None:
    for sysid in (1, 2):
        (tmp_path / f"vehicle-{sysid}.tlog").write_bytes(b"")
    (tmp_path / "epochs.jsonl").write_text(
        json.dumps(synthetic.epoch_record(0, 0, "pair", {2: (1.0, 0.0, 0.0)}, "start")) + "\n",
        encoding="utf-8",
    )
    values = json.loads(
        metrics_json(compute_metrics(load_run(tmp_path, RunSpec(goal_enu_m=(0.0, 0.0, 1.0)))))
    )
    assert values["vehicles"] == [1, 2]
    assert values["duration_s"] is None
    assert values["formation"]["converged"] is False
    assert values["separation"]["min_m"] is None
    assert values["goal"]["error_m"] is None
    assert values["energy"]["total_n_s"] is None
