"""``swarm-gcs sitl`` as the GCS starts it: endpoint lines, ``ready``, clean stop, one-line errors."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from protocols.mavlink_dialect import mavutil
from tests.integration.sitl.conftest import TIMEOUT_S, wait_for

pytestmark = pytest.mark.integration

_COMMAND = [sys.executable, "-m", "gcs.cli", "sitl"]


def _start(*options: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*_COMMAND, *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _run_to_error(*options: str) -> str:
    """Run a command that must fail with a one-line error (exit 2); return that line."""
    result = subprocess.run(
        [*_COMMAND, *options], check=False, capture_output=True, text=True, timeout=TIMEOUT_S
    )
    assert result.returncode == 2, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


def _endpoint_lines(process: subprocess.Popen[str]) -> list[str]:
    assert process.stdout is not None
    lines = []
    while (line := process.stdout.readline().strip()) != "ready":
        assert line, f"the simulator exited before 'ready': {process.communicate(timeout=TIMEOUT_S)}"
        lines.append(line)
    return lines


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_prints_endpoints_serves_and_stops_cleanly(stop_signal: signal.Signals) -> None:
    process = _start("--count", "3", "--tcp-base-port", "0", "--speedup", "5")
    try:
        lines = _endpoint_lines(process)
        assert [line.split()[:2] for line in lines] == [["vehicle", "1"], ["vehicle", "2"], ["vehicle", "3"]]
        assert all(line.split()[2].startswith("tcp:127.0.0.1:") for line in lines)
        link = mavutil.mavlink_connection(lines[2].split()[2], source_system=255, autoreconnect=False)
        heartbeat = wait_for(link, "HEARTBEAT")
        assert heartbeat.get_srcSystem() == 3
        link.close()
        process.send_signal(stop_signal)
        _, stderr = process.communicate(timeout=TIMEOUT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 0, stderr
    assert "Traceback" not in stderr


@pytest.mark.parametrize(
    ("options", "named"),
    [
        (["--count", "0"], "--count"),
        (["--count", "two"], "--count"),
        (["--count", "300"], "--count"),
        (["--speedup", "-1"], "--speedup"),
        (["--control-period-us", "15000", "--physics-step-us", "2000"], "--control-period-us"),
        (["--clock", "sundial"], "--clock"),
        (["--world", "/nonexistent/world.yaml"], "world.yaml"),
        (["--silence", "2"], "--silence"),
        (["--silence", "two@3"], "--silence"),
        (["--silence", "1@-3"], "--silence"),
        (["--count", "2", "--silence", "3@1"], "no vehicle 3"),
        (["--silence", "1@1", "--silence", "1@2"], "--silence"),
    ],
)
def test_bad_arguments_give_one_line_errors(options: list[str], named: str) -> None:
    assert named in _run_to_error("--tcp-base-port", "0", *options)


def test_bad_world_file_names_the_file_and_field(tmp_path: Path) -> None:
    world = tmp_path / "world.yaml"
    world.write_text("obstacles:\n  - kind: circle\n    center_m: [0, 0]\n    radius_m: -2\n")
    error = _run_to_error("--tcp-base-port", "0", "--world", str(world))
    assert str(world) in error
    assert "radius_m" in error


def test_a_port_in_use_is_a_one_line_error() -> None:
    process = _start("--count", "1", "--tcp-base-port", "0")
    try:
        port = _endpoint_lines(process)[0].split()[2].rsplit(":", 1)[1]
        error = _run_to_error("--tcp-base-port", port)
    finally:
        process.terminate()
        process.communicate(timeout=TIMEOUT_S)
    assert port in error
