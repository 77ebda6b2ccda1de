"""A formation switch that links vehicles that were not neighbours before flies through.

The paper's S3 case 2 (diamond → single file through a gap → diamond) on a nearest-1 topology:
each switch gives some vehicles a neighbour they did not listen to before. Agents subscribe to
those neighbours as soon as the epoch is announced (seconds ahead), not at the switch step, whose
states they would otherwise miss: every such switch used to end the run with "neighbours [...]
sent no state for t=... within 2 s; landing".
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.scenarios.conftest import Flight, edited_mission

pytestmark = [pytest.mark.scenario, pytest.mark.integration]


def test_a_switch_to_new_neighbours_on_a_sparse_topology_flies_through(fly: Flight, tmp_path: Path) -> None:
    def nearest_one(document: dict) -> None:
        document["topology"] = {"kind": "nearest_k", "k": 1}
        document["outputs"]["plots"] = False

    result = fly(edited_mission("paper-s3-case2-gap", tmp_path / "gap-nearest-1.yaml", nearest_one))
    assert result.ok, result.reasons
    assert {o.status for o in result.outcomes.values()} == {"landed"}
    assert [s["to"] for s in result.metrics["switches"]] == ["line", "diamond"]
    assert result.metrics["collisions"]["count"] == 0
