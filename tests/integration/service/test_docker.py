"""``docker/``: the compose file is well formed and refers to what the image holds, the SITL container's
world is the mission's, and the containers' entry commands, run as the image runs them (the same
``swarm-gcs`` argv, on loopback instead of the compose network), fly the compose mission through the
service's API to a good end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from protocols.mission import Mission
from protocols.world import World
from tests.integration.service.conftest import free_port_block, start_service, stop_service

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[3]
DOCKER = ROOT / "docker"
IMAGE_ROOT = "/opt/swarm-gcs/"  # the Dockerfile's WORKDIR, where it copies the repository's files
COMPOSE = yaml.safe_load((DOCKER / "compose.yaml").read_text())


def _on_this_machine(argv: list[str]) -> list[str]:
    return [a.replace(IMAGE_ROOT, f"{ROOT}/") for a in argv]


def test_the_compose_file_names_one_image_and_files_it_holds() -> None:
    services = COMPOSE["services"]
    assert set(services) == {"sitl", "gcs"}
    assert services["sitl"]["build"]["dockerfile"] == "docker/Dockerfile"
    assert {s["image"] for s in services.values()} == {"swarm-gcs:local"}
    dockerfile = (DOCKER / "Dockerfile").read_text()
    assert f"WORKDIR {IMAGE_ROOT.rstrip('/')}" in dockerfile
    for service in services.values():
        for argument in service["command"]:
            if argument.startswith(IMAGE_ROOT):
                relative = argument.removeprefix(IMAGE_ROOT)
                assert (ROOT / relative).exists(), argument
                assert any(
                    relative.startswith(line.split()[1])
                    for line in dockerfile.splitlines()
                    if line.startswith("COPY ")
                ), f"the image does not copy {relative}"


def test_the_sitl_container_world_is_the_missions() -> None:
    """The world the supervisor would give a built-in SITL of its own for the same vehicles."""
    document = yaml.safe_load((DOCKER / "missions" / "compose-diamond.yaml").read_text())
    assert [v["connection"] for v in document["vehicles"]] == [f"tcp:sitl:{5760 + 10 * i}" for i in range(4)]
    for vehicle in document["vehicles"]:
        vehicle["connection"] = "sitl"
    world = World.model_validate(json.loads((DOCKER / "compose-world.json").read_text()))
    assert world == Mission.model_validate(document).world()


def test_the_entry_commands_fly_the_compose_mission(tmp_path: Path) -> None:
    sitl_argv = _on_this_machine(COMPOSE["services"]["sitl"]["command"])
    base = free_port_block(4)
    sitl_argv[sitl_argv.index("--bind") + 1] = "127.0.0.1"
    sitl_argv[sitl_argv.index("--tcp-base-port") + 1] = str(base)
    sitl = subprocess.Popen([sys.executable, "-m", "gcs.cli", *sitl_argv], stdout=subprocess.PIPE, text=True)
    try:
        assert sitl.stdout is not None
        lines = [sitl.stdout.readline() for _ in range(5)]
        assert lines[-1].strip() == "ready", lines
        serve_argv = _on_this_machine(COMPOSE["services"]["gcs"]["command"])
        assert serve_argv[0] == "serve"
        missions = Path(serve_argv[serve_argv.index("--missions") + 1])
        service = start_service(tmp_path / "runs", missions)
        try:
            text = (missions / "compose-diamond.yaml").read_text()
            for i in range(4):
                text = text.replace(f"tcp:sitl:{5760 + 10 * i}", f"tcp:127.0.0.1:{base + 10 * i}")
            text = text.replace("/runs/compose-diamond", str(tmp_path / "unused"))
            started = service.request(
                "POST", "/api/runs", {"yaml": text, "file_name": "compose-diamond.yaml"}
            )
            assert started.status == 201, started.text
            frames = [m for m in service.frames(started.body["id"]) if m["type"] == "frame"]
            assert frames[-1]["status"] == "ok", frames[-1]["events"]
        finally:
            stop_service(service)
    finally:
        sitl.terminate()
        sitl.wait(10)
        if sitl.stdout is not None:
            sitl.stdout.close()
