"""``docker/compose.yaml`` as a compose tool reads it, and the SITL container's health probe.

The file is checked by the tool users run, ``config`` only (it resolves and validates the file
against the compose specification and needs no daemon): Debian 12's ``docker-compose`` 1.29
(``.ci/run`` installs it), or the compose plugin where it is there. Both must accept it, so the
file keeps to what both read (no top-level ``name:``: the project name is in ``docker/.env``).
The health probe, which holds the agents' containers back until the SITL serves every vehicle,
must probe the SITL's last vehicle's port and fail while nothing listens there.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.integration

DOCKER = Path(__file__).resolve().parents[3] / "docker"
COMPOSE = DOCKER / "compose.yaml"


def _compose_tool() -> list[str] | None:
    """The compose command on this machine: Debian 12's docker-compose, else the docker plugin."""
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    if shutil.which("docker"):
        probe = subprocess.run(["docker", "compose", "version"], capture_output=True, check=False)
        if probe.returncode == 0:
            return ["docker", "compose"]
    return None


def test_the_compose_tool_accepts_the_file_and_resolves_the_agents_wait() -> None:
    tool = _compose_tool()
    if tool is None:
        pytest.skip("no docker-compose and no docker compose plugin (apt-get install docker-compose)")
    environment = {**os.environ, "DOCKER_HOST": "unix:///nonexistent"}  # no daemon: config only
    environment.pop("SWARM_GCS_TOKEN", None)
    environment.pop("SWARM_GCS_BASE", None)
    done = subprocess.run(
        [*tool, "-f", str(COMPOSE), "config"],
        capture_output=True,
        text=True,
        env=environment,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "WARN" not in done.stderr.upper(), done.stderr  # an unset variable, an obsolete key
    resolved = yaml.safe_load(done.stdout)
    services = resolved["services"]
    assert sorted(services) == ["agents-a", "agents-b", "gcs", "sitl"]
    assert services["sitl"]["build"]["args"]["BASE"] == "debian:bookworm-slim"  # the registry default
    for name in ("agents-a", "agents-b"):
        assert services[name]["depends_on"]["sitl"]["condition"] == "service_healthy", name
    assert services["gcs"]["environment"]["SWARM_GCS_TOKEN"] in ("", None)  # printed at start instead


def _probe_argv(port: int) -> list[str]:
    """The SITL's healthcheck command as the image runs it, aimed at ``port`` on this machine."""
    sitl = yaml.safe_load(COMPOSE.read_text())["services"]["sitl"]
    kind, *argv = sitl["healthcheck"]["test"]
    assert kind == "CMD"
    command = sitl["command"]
    count, base = (
        int(command[command.index("--count") + 1]),
        int(command[command.index("--tcp-base-port") + 1]),
    )
    last = str(base + 10 * (count - 1))  # ArduPilot's convention: 10 ports per vehicle
    assert last in argv[-1], argv
    return [argv[0], *argv[1:-1], argv[-1].replace(last, str(port))]


def test_the_sitl_health_probe_fails_until_the_last_vehicles_port_listens() -> None:
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        port = server.getsockname()[1]
        refused = subprocess.run(_probe_argv(port), capture_output=True, timeout=30, check=False)
        server.listen()
        served = subprocess.run(_probe_argv(port), capture_output=True, timeout=30, check=False)
    assert refused.returncode != 0
    assert served.returncode == 0, served.stderr
