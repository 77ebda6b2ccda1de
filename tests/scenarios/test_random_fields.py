"""Generality (issue 5): seeded random obstacle fields flown over the real path.

Two fields, solvable by construction (``tests/scenarios/random_fields.py``): a 4-vehicle diamond
and a 6-vehicle V, each among circles and walls beside a 35 m route at the S3 missions' 1 m/s
cruise. Each flies with the SITL subprocess, sockets, zenoh and lockstep, and is judged from
``metrics.json``: no collision, the obstacle margin and the minimum separation kept, the leader
within 0.5 m of the goal. A field whose goal is boxed in by walls is refused before anything
starts, with the planner's "no feasible path" sentence.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.run.supervisor import RunResult, Supervisor
from protocols.errors import UserError
from protocols.world import Segment
from tests.scenarios.conftest import Flight, assert_passed_safely
from tests.scenarios.random_fields import GOAL_M, WALL_THICKNESS_M, random_field, write_mission

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

GOAL_RADIUS_M = 0.5
# (vehicles, formation kind, spacing in metres, obstacles, seed)
FIELDS = {
    "four-diamond": (4, "diamond", 6.0, 4, 41),
    "six-v": (6, "v", 4.0, 4, 61),
}


@pytest.fixture(scope="module", params=sorted(FIELDS))
def field_run(
    request: pytest.FixtureRequest, fly: Flight, tmp_path_factory: pytest.TempPathFactory
) -> RunResult:
    count, kind, spacing_m, obstacles, seed = FIELDS[request.param]
    field = random_field(np.random.default_rng(seed), kind, count, spacing_m, obstacles)
    target = tmp_path_factory.mktemp("fields") / f"random-{request.param}.yaml"
    return fly(
        write_mission(target, f"random-{request.param}", kind, count, spacing_m=spacing_m, obstacles=field)
    )


def test_a_random_field_is_passed_safely_to_the_goal(field_run: RunResult) -> None:
    assert field_run.ok, field_run.reasons
    metrics = field_run.metrics
    # The field matters: the swarm changed its topology for it and came back to its formation.
    assert metrics["switches"]
    assert metrics["epochs"][-1]["formation"] == metrics["epochs"][0]["formation"]
    assert_passed_safely(metrics, GOAL_RADIUS_M)


def test_a_goal_boxed_in_by_walls_is_refused_before_take_off(tmp_path: Path) -> None:
    x, y, half = GOAL_M[0], GOAL_M[1], 3.0
    corners = [(x - half, y - half), (x + half, y - half), (x + half, y + half), (x - half, y + half)]
    box = [
        Segment(start_m=a, end_m=b, thickness_m=WALL_THICKNESS_M)
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True)
    ]
    mission = write_mission(tmp_path / "boxed.yaml", "boxed", "diamond", 4, spacing_m=6.0, obstacles=box)
    with pytest.raises(UserError, match="no feasible path"):
        Supervisor(mission, tmp_path / "run")
    assert not (tmp_path / "run").exists()
