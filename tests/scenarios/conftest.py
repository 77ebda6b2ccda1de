"""Helpers for the whole-mission scenario tests: fly a mission file into a temporary run directory."""

from __future__ import annotations

import socket
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from gcs.run.supervisor import RunResult, Supervisor

MISSIONS = Path(__file__).resolve().parents[2] / "missions"

Flight = Callable[..., RunResult]


@pytest.fixture(scope="module")
def fly(tmp_path_factory: pytest.TempPathFactory) -> Flight:
    """Fly ``missions/<name>.yaml`` (or a given path) with the real SITL subprocess, sockets and zenoh."""

    def run(mission: str | Path, agents: str = "threads", **options: object) -> RunResult:
        path = Path(mission) if isinstance(mission, Path) else MISSIONS / f"{mission}.yaml"
        out_dir = tmp_path_factory.mktemp(f"{path.stem}-{agents}")
        return Supervisor(path, out_dir, agents=agents, **options).run()  # type: ignore[arg-type]

    return run


def edited_mission(source: str, target: Path, edit: Callable[[dict], None]) -> Path:
    """Write a copy of ``missions/<source>.yaml`` changed by ``edit`` (a function of the YAML dict)."""
    document = yaml.safe_load((MISSIONS / f"{source}.yaml").read_text())
    edit(document)
    target.write_text(yaml.safe_dump(document))
    return target


def refused_endpoint() -> str:
    """A TCP connection string to a port bound by nobody listening: connecting is refused."""
    with socket.socket() as unused:
        unused.bind(("127.0.0.1", 0))
        return f"tcp:127.0.0.1:{unused.getsockname()[1]}"


def s1_with_f3_unreachable(target: Path, endpoint: str) -> Path:
    """Scenario 1 with F3 (vehicle 4) at ``endpoint`` instead of the SITL, its model given (no
    parameters to read from a vehicle that never answers)."""

    def unreachable_f3(document: dict) -> None:
        document["vehicles"][3]["connection"] = endpoint
        document["vehicles"][3]["model"] = {"mass_kg": 0.26, "max_thrust_n": 7.7}

    return edited_mission("paper-s1-diamond", target, unreachable_f3)


def assert_passed_safely(metrics: dict, goal_radius_m: float) -> None:
    """The issue's safety judgement of an obstacle run, from its metrics.json: no collision,
    clearance at least the margin, separation at least the minimum in every epoch (transitions
    included), the leader within ``goal_radius_m`` of the goal."""
    assert metrics["collisions"]["count"] == 0
    assert metrics["obstacles"]["min_clearance_m"] >= metrics["obstacles"]["margin_m"]
    assert metrics["separation"]["min_m"] >= metrics["separation"]["required_m"]
    for epoch in metrics["epochs"]:
        assert epoch["min_separation_m"] >= metrics["separation"]["required_m"]
    assert metrics["goal"]["error_m"] <= goal_radius_m
