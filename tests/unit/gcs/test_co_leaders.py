"""Several leaders in one mission file (FlightProgram.pinned): the first is the swarm leader, every
other one a co-leader pinned to its own slot, and a source of the graph's hops."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.core.consensus import consensus_target
from gcs.flight.plan import leader_hops_of
from gcs.flight.program import FlightProgram
from gcs.flight.switching import mission_plan
from gcs.flight.takeoff_check import takeoff_problems
from protocols.mission import Mission, load_mission

ROOT = Path(__file__).resolve().parents[3]
MISSION = ROOT / "tests/scenarios/missions/line-two-leaders-chain.yaml"
START_US = 5_000_000


@pytest.fixture(scope="module")
def program() -> FlightProgram:
    mission = load_mission(MISSION)
    return FlightProgram.build(mission, mission_plan(mission), START_US)


def test_every_leader_of_the_file_is_pinned_and_the_first_leads(program: FlightProgram) -> None:
    epoch = program.epoch(program.first_epoch)
    assert program.mission.leader_ids() == (1, 8)
    assert epoch.leader_of_team == {0: 1} and program.swarm_leader == 1
    assert program.pinned(epoch) == {1, 8}


def test_a_co_leader_is_pinned_to_the_swarm_reference_plus_its_slot(program: FlightProgram) -> None:
    epoch = program.epoch(program.first_epoch)
    for t_us in (START_US, 12_000_000, 20_000_000, 30_000_000):
        swarm = program.pinned_reference(epoch, 1, t_us)
        own = program.pinned_reference(epoch, 8, t_us)
        assert swarm is not None and own is not None
        # The swarm's reference; the consensus pins A8 to it plus A8's slot (14, 0, 0).
        assert np.allclose(own.pos_enu_m, swarm.pos_enu_m) and np.allclose(own.vel_enu_mps, swarm.vel_enu_mps)
        target = consensus_target(
            (14.0, 0.0, 0.0), [], tuple(map(tuple, (own.pos_enu_m, own.vel_enu_mps, own.acc_enu_mps2)))
        )
        assert np.allclose(np.subtract(target[0], swarm.pos_enu_m), [14.0, 0.0, 0.0])
    assert program.pinned_reference(epoch, 4, START_US) is None  # a follower


def test_hops_count_from_every_pinned_vehicle(program: FlightProgram) -> None:
    epoch = program.epoch(program.first_epoch)
    assert leader_hops_of(epoch) == {s: s - 1 for s in range(1, 9)}  # from the swarm leader alone
    assert leader_hops_of(epoch, program.pinned(epoch)) == {1: 0, 2: 1, 3: 2, 4: 3, 5: 3, 6: 2, 7: 1, 8: 0}


def test_the_take_off_of_a_mission_with_two_leaders_is_checked(program: FlightProgram) -> None:
    assert takeoff_problems(program.mission, None) == []


def test_a_co_leader_of_a_turning_formation_is_given_its_slots_motion() -> None:
    """Under ``rotate_with_heading`` the slots turn with the path: the consensus adds a co-leader's
    slot position, the reference must add the slot's rate (else the co-leader lags its turning slot)."""
    document = yaml.safe_load((ROOT / "tests/scenarios/missions/v-north-then-east.yaml").read_text())
    second = document["vehicles"][1]
    second["role"] = "leader"
    mission = Mission.model_validate(document)
    program = FlightProgram.build(mission, mission_plan(mission), START_US)
    epoch = program.epoch(program.first_epoch)
    sysid = second["system_id"]
    turning = [
        t for t in range(START_US, program.flight.land_t_us, 100_000) if program.offsets_at(0, t) is not None
    ]
    rates = []
    for t_us in turning:
        moving = program.offsets_at(epoch.epoch, t_us)
        assert moving is not None
        lead = program.pinned_reference(epoch, 1, t_us)
        own = program.pinned_reference(epoch, sysid, t_us)
        assert lead is not None and own is not None
        assert np.allclose(own.pos_enu_m, lead.pos_enu_m)
        assert np.allclose(own.vel_enu_mps - lead.vel_enu_mps, moving.rates_mps[sysid])
        rates.append(float(np.linalg.norm(moving.rates_mps[sysid])))
    assert max(rates) > 0.1  # the formation did turn
