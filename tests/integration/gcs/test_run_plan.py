"""The pure parts of a mission run: the flight plan every agent derives, epoch 0 and its timeline record."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.flight.plan import NOMINAL_START_T_US, flight_plan
from gcs.flight.program import start_epoch
from gcs.results.report import read_timeline
from gcs.run.timeline import epoch_record
from protocols.codec import decode_epoch, encode_epoch
from protocols.mission import load_mission

S1 = Path(__file__).resolve().parents[3] / "missions" / "paper-s1-diamond.yaml"


@pytest.fixture(scope="module")
def mission():
    return load_mission(S1)


def test_flight_plan_starts_at_the_leader_and_lands_at_the_goal(mission) -> None:
    plan = flight_plan(mission, NOMINAL_START_T_US)
    period = mission.timing.control_period_us
    assert plan.start_t_us < plan.land_t_us < plan.touchdown_t_us
    assert plan.land_t_us % period == 0 and plan.touchdown_t_us % period == 0
    np.testing.assert_allclose(plan.reference_at(plan.start_t_us).pos_enu_m, [0.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(plan.reference_at(plan.land_t_us).pos_enu_m, [0.0, 10.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(plan.reference_at(plan.land_t_us).vel_enu_mps, 0.0, atol=1e-9)
    np.testing.assert_allclose(plan.reference_at(plan.touchdown_t_us).pos_enu_m, [0.0, 10.0, 0.0], atol=1e-9)


def test_flight_plan_is_the_same_for_every_agent_and_shifts_with_the_start(mission) -> None:
    a = flight_plan(mission, NOMINAL_START_T_US)
    b = flight_plan(mission, NOMINAL_START_T_US + 1_000_000)
    assert b.land_t_us - a.land_t_us == 1_000_000
    assert b.touchdown_t_us - a.touchdown_t_us == 1_000_000


def test_start_epoch_has_one_team_the_mission_graph_both_ways_and_round_trips(mission) -> None:
    epoch = start_epoch(mission, NOMINAL_START_T_US)
    assert epoch.leader_of_team == {0: 1}
    assert set(epoch.team_of.values()) == {0}
    assert all((j, i) in epoch.edges for i, j in epoch.edges)
    assert {j for i, j in epoch.edges if i == 2} == mission.neighbours()[2]
    assert decode_epoch(encode_epoch(epoch)) == epoch


def test_epoch_record_is_what_the_results_reader_expects(mission, tmp_path: Path) -> None:
    import json

    epoch = start_epoch(mission, NOMINAL_START_T_US)
    path = tmp_path / "epochs.jsonl"
    path.write_text(
        json.dumps(epoch_record(epoch)) + "\n" + json.dumps({"time_us": 9_000_000, "phase": "land"})
    )
    epochs, phases = read_timeline(path)
    assert len(epochs) == 1
    assert phases == ((9.0, "land"),)
