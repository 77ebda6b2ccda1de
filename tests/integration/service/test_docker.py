"""``docker/``: the compose file is well formed and refers to what the image holds, the SITL container's
world is the mission's, the agents' containers fly every vehicle once over the TLS channel the
mission names, and the containers' entry commands, run as the image runs them (the same
``swarm-gcs`` argv, on loopback instead of the compose network, with secrets made for the test),
fly the compose mission through the service's API with agents "external" to a good end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gcs.run.supervisor import free_tcp_port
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
    assert set(services) == {"sitl", "gcs", "agents-a", "agents-b"}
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


def _option(argv: list[str], name: str) -> list[str]:
    return [argv[i + 1] for i, a in enumerate(argv) if a == name]


def test_the_agents_containers_fly_every_vehicle_over_the_missions_tls_channel() -> None:
    services = COMPOSE["services"]
    mission = yaml.safe_load((DOCKER / "missions" / "compose-diamond.yaml").read_text())
    agents = [services[name]["command"] for name in ("agents-a", "agents-b")]
    flown = [int(sysid) for argv in agents for sysid in _option(argv, "--vehicle")]
    assert sorted(flown) == [v["system_id"] for v in mission["vehicles"]]  # each once
    (listen,) = mission["zenoh"]["listen"]
    assert listen.startswith("tls/")  # across containers: TLS, never plain TCP (docs/SECURITY.md)
    secrets = Path(mission["zenoh"]["secrets"])
    for name in ("gcs", "agents-a", "agents-b"):
        assert f"./secrets:{secrets.parent}:ro" in services[name]["volumes"], name
        assert "runs:/runs" in services[name]["volumes"], name
    for argv in agents:
        assert argv[:2] == ["agent", IMAGE_ROOT + "docker/missions/compose-diamond.yaml"]
        assert _option(argv, "--zenoh-connect") == ["tls/gcs:" + listen.rsplit(":", 1)[1]]
        (out,) = _option(argv, "--out")
        assert out.startswith("/runs/")  # the volume the service sees at the same path
    assert "secrets/" in (DOCKER / ".gitignore").read_text().split()


def _make_secrets(directory: Path) -> Path:
    """``docker/make-secrets.sh`` as a user runs it, into a copy of it in ``directory``."""
    script = directory / "make-secrets.sh"
    script.write_text((DOCKER / "make-secrets.sh").read_text())
    subprocess.run(["sh", str(script)], check=True, capture_output=True)
    return directory / "secrets" / "swarm.yaml"


def test_the_entry_commands_fly_the_compose_mission(tmp_path: Path) -> None:
    sitl_argv = _on_this_machine(COMPOSE["services"]["sitl"]["command"])
    base = free_port_block(4)
    zenoh_port = free_tcp_port()
    sitl_argv[sitl_argv.index("--bind") + 1] = "127.0.0.1"
    sitl_argv[sitl_argv.index("--tcp-base-port") + 1] = str(base)
    secrets = _make_secrets(tmp_path)
    missions = tmp_path / "missions"
    missions.mkdir()
    text = (DOCKER / "missions" / "compose-diamond.yaml").read_text()
    for i in range(4):
        text = text.replace(f"tcp:sitl:{5760 + 10 * i}", f"tcp:127.0.0.1:{base + 10 * i}")
    text = text.replace("tls/0.0.0.0:7447", f"tls/127.0.0.1:{zenoh_port}").replace(
        "/secrets/swarm.yaml", str(secrets)
    )
    (missions / "compose-diamond.yaml").write_text(
        text.replace("/runs/compose-diamond", str(tmp_path / "unused"))
    )
    sitl = subprocess.Popen([sys.executable, "-m", "gcs.cli", *sitl_argv], stdout=subprocess.PIPE, text=True)
    agents: list[subprocess.Popen] = []
    try:
        assert sitl.stdout is not None
        lines = [sitl.stdout.readline() for _ in range(5)]
        assert lines[-1].strip() == "ready", lines
        serve_argv = COMPOSE["services"]["gcs"]["command"]
        assert serve_argv[0] == "serve" and _option(serve_argv, "--missions") == [
            IMAGE_ROOT + "docker/missions"
        ]
        service = start_service(tmp_path / "runs", missions)
        try:
            started = service.request(
                "POST", "/api/runs", {"name": "compose-diamond.yaml", "agents": "external"}
            )
            assert started.status == 201, started.text
            for name in ("agents-a", "agents-b"):
                argv = COMPOSE["services"][name]["command"]
                argv = [a.replace(IMAGE_ROOT + "docker/missions", str(missions)) for a in argv]
                argv = [a.replace("tls/gcs:7447", f"tls/127.0.0.1:{zenoh_port}") for a in argv]
                argv = [a.replace("/runs/", f"{tmp_path}/runs/") for a in argv]
                agents.append(
                    subprocess.Popen(
                        [sys.executable, "-m", "gcs.cli", *argv], stdout=subprocess.PIPE, text=True
                    )
                )
            frames = [m for m in service.frames(started.body["id"]) if m["type"] == "frame"]
            assert frames[-1]["status"] == "ok", frames[-1]["events"]
            assert [agent.wait(60) for agent in agents] == [0, 0]
            run_dir = tmp_path / "runs" / started.body["id"]
            assert sorted(p.name for p in run_dir.glob("*.tlog")) == [
                f"vehicle-{s}.tlog" for s in (1, 2, 3, 4)
            ]
        finally:
            stop_service(service)
    finally:
        for process in (*agents, sitl):
            if process.poll() is None:
                process.terminate()
                process.wait(10)
            if process.stdout is not None:
                process.stdout.close()
