"""Several leaders in one mission (docs/DESIGN.md, "Several leaders"), over the real path in lockstep:
eight abreast on a chain with a leader at each end, through a turn of the route, against the same
flight with the west leader alone. Judged from the logged telemetry (``metrics.json``)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from gcs.run.supervisor import RunResult
from tests.scenarios.conftest import Flight

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

MISSION = Path(__file__).resolve().parent / "missions" / "line-two-leaders-chain.yaml"


def _one_leader(target: Path) -> Path:
    """The same mission with A8 a follower: the west leader alone."""
    document = yaml.safe_load(MISSION.read_text())
    for vehicle in document["vehicles"]:
        if vehicle["name"] == "A8":
            vehicle["role"] = "follower"
    target.write_text(yaml.safe_dump(document))
    return target


@pytest.fixture(scope="module")
def flights(fly: Flight, tmp_path_factory: pytest.TempPathFactory) -> tuple[RunResult, RunResult]:
    return fly(MISSION), fly(_one_leader(tmp_path_factory.mktemp("m") / "one-leader.yaml"))


def test_a_co_leader_at_the_far_end_of_a_chain_flies_the_mission_within_its_limits(
    flights: tuple[RunResult, RunResult],
) -> None:
    both, _ = flights
    assert both.ok, both.reasons
    assert {o.status for o in both.outcomes.values()} == {"landed"}
    metrics = both.metrics
    assert metrics["goal"]["leader"] == 1 and metrics["goal"]["error_m"] <= 0.2
    assert metrics["collisions"]["count"] == 0
    assert metrics["formation"]["converged"]


def test_it_holds_the_line_tighter_than_the_swarm_leader_alone(flights: tuple[RunResult, RunResult]) -> None:
    """The far end of the chain is pinned to the reference instead of seven hops from it."""
    both, alone = flights
    print(
        "\nsteady RMS / peak m, two leaders:",
        both.metrics["formation"]["steady_state_rms_m"],
        both.metrics["formation"]["steady_state_peak_m"],
        "; one:",
        alone.metrics["formation"]["steady_state_rms_m"],
        alone.metrics["formation"]["steady_state_peak_m"],
    )
    assert both.metrics["formation"]["steady_state_rms_m"] < alone.metrics["formation"]["steady_state_rms_m"]
    assert (
        both.metrics["formation"]["steady_state_peak_m"] < alone.metrics["formation"]["steady_state_peak_m"]
    )
