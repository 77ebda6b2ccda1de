"""Paper scenario 1 (diamond, climb then fly to (0, 10, 10)) over the real path, judged from the logs.

Also the determinism requirements: agents as separate processes (one per vehicle, or a few groups)
give byte-identical ``metrics.json`` to agents in one process. That is the same mission flown again
as well (a second run in the same arrangement was a test of its own, and cost a flight).
"""

from __future__ import annotations

import pytest

from gcs.run.supervisor import RunResult
from tests.scenarios.conftest import Flight

pytestmark = [pytest.mark.scenario, pytest.mark.integration]


@pytest.fixture(scope="module")
def s1(fly: Flight) -> RunResult:
    return fly("paper-s1-diamond")


def test_s1_flies_and_lands(s1: RunResult) -> None:
    assert s1.ok, s1.reasons
    assert {o.status for o in s1.outcomes.values()} == {"landed"}
    assert sorted(p.name for p in s1.out_dir.glob("vehicle-*.tlog")) == [
        f"vehicle-{i}.tlog" for i in (1, 2, 3, 4)
    ]
    assert (s1.out_dir / "trajectories_3d.png").stat().st_size > 0


def test_s1_formation_converges_within_5_s_of_liftoff(s1: RunResult) -> None:
    formation = s1.metrics["formation"]
    assert formation["converged"]
    assert formation["convergence_after_liftoff_s"] <= 5.0
    assert formation["steady_state_rms_m"] <= 0.02


def test_s1_no_collision_and_goal_reached(s1: RunResult) -> None:
    assert s1.metrics["collisions"]["count"] == 0
    assert s1.metrics["separation"]["min_m"] >= s1.metrics["separation"]["required_m"]
    assert s1.metrics["goal"]["error_m"] <= 0.2


def test_agents_as_processes_give_the_same_metrics(s1: RunResult, fly: Flight) -> None:
    separate = fly("paper-s1-diamond", agents="processes")
    assert separate.ok, separate.reasons
    assert (separate.out_dir / "metrics.json").read_bytes() == (s1.out_dir / "metrics.json").read_bytes()


def test_agents_in_groups_of_processes_give_the_same_metrics(s1: RunResult, fly: Flight) -> None:
    grouped = fly("paper-s1-diamond", agents="groups:2")
    assert grouped.ok, grouped.reasons
    assert (grouped.out_dir / "metrics.json").read_bytes() == (s1.out_dir / "metrics.json").read_bytes()
