"""Plan phases as formation epochs: what crosses the channel matches the plan."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs.core.plan_epochs import formation_epoch, phase_offsets_enu, trigger_time_us
from gcs.core.planner import plan_mission
from gcs.core.planner_mission import planner_config_from_mission
from protocols.codec import decode_epoch, encode_epoch
from protocols.mission import load_mission

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def _case1_plan():
    mission = load_mission(MISSIONS / "paper-s3-case1-split.yaml")
    return plan_mission(planner_config_from_mission(mission), mission.obstacles).plan


def test_every_phase_encodes_and_round_trips() -> None:
    plan = _case1_plan()
    for index, phase in enumerate(plan.phases):
        epoch = formation_epoch(plan, index, trigger_time_us(plan, phase, 1_000_000))
        assert decode_epoch(encode_epoch(epoch)) == epoch
        assert epoch.epoch == index and epoch.cause == phase.cause
        assert {(a, b) for a, b in epoch.edges} >= {(b, a) for a, b in phase.edges}
        np.testing.assert_allclose(epoch.team_waypoints_enu_m[0], plan.leader_path_enu_m)


def test_split_epoch_gives_the_second_team_its_path_and_relative_offsets() -> None:
    plan = _case1_plan()
    index = next(k for k, p in enumerate(plan.phases) if p.formation == "split")
    phase = plan.phases[index]
    epoch = formation_epoch(plan, index, 0)
    assert set(epoch.team_waypoints_enu_m) == {0, 1}
    assert epoch.team_waypoints_enu_m[1] == phase.team_waypoints_enu_m[1]
    for team, head in phase.leader_of_team.items():
        assert epoch.offsets_enu_m[head] == (0.0, 0.0, 0.0)
        assert epoch.team_of[head] == team
    # A "trail" follower is spacing metres behind its leader along the team path.
    follower = next(s for s, t in phase.team_of.items() if t == 1 and s != phase.leader_of_team[1])
    offset = phase_offsets_enu(plan, phase, phase.trigger_s_m + 20.0)[follower]
    assert 9.0 <= np.hypot(offset[0], offset[1]) <= 10.0 + 1e-9


def test_trigger_time_counts_distance_at_cruise_speed() -> None:
    plan = _case1_plan()
    phase = plan.phases[-1]
    expected = 5_000_000 + round(1e6 * phase.trigger_s_m / plan.cruise_speed_mps)
    assert trigger_time_us(plan, phase, 5_000_000) == expected
