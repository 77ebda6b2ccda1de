"""The planner on the paper's scenario 3 geometries (pure, no flight) and its refusals."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gcs.core.plan import Plan, PlanResult
from gcs.core.plan_check import rollout
from gcs.core.planner import PlannerConfig, plan_mission
from gcs.core.planner_mission import planner_config_from_mission
from protocols.errors import UserError
from protocols.geometry import distance_to_obstacles
from protocols.graph import check_leader_paths
from protocols.mission import Mission, load_mission
from protocols.world import Circle

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def _load(name: str) -> tuple[Mission, PlannerConfig]:
    mission = load_mission(MISSIONS / name)
    return mission, planner_config_from_mission(mission)


def _assert_safe(plan: Plan, config: PlannerConfig, obstacles: list, step_m: float = 0.1) -> np.ndarray:
    """Roll the plan out finely and measure clearance with the shared geometry module."""
    end = plan.phases[-1].trigger_s_m + 3 * plan.transition_m + 1.0
    s = np.arange(0.0, max(end, _path_length(plan)) + step_m, step_m)
    positions = rollout(plan, s)
    if obstacles:
        clearance = distance_to_obstacles(positions.reshape(-1, 2), obstacles)
        # Sampling at step_m can only overestimate the true least clearance by step_m / 2.
        assert clearance.min() >= config.clearance_m - step_m / 2 - 1e-6
    i, j = np.triu_indices(positions.shape[1], k=1)
    distances = np.linalg.norm(positions[:, i] - positions[:, j], axis=-1)
    assert distances.min() >= config.min_separation_m - 1e-6
    return positions


def _path_length(plan: Plan) -> float:
    path = np.asarray(plan.leader_path_enu_m)[:, :2]
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def _assert_reaches_goal_in_nominal(plan: Plan, config: PlannerConfig) -> None:
    np.testing.assert_allclose(plan.leader_path_enu_m[-1][:2], config.goal_enu_m)
    last = plan.phases[-1]
    assert last.formation == config.nominal_name
    assert sorted(last.offsets_m[s][:2] for s in config.sysids) == sorted(config.nominal_offsets_m)


def _assert_topologies_valid(plan: Plan) -> None:
    for phase in plan.phases:
        index = {sysid: k for k, sysid in enumerate(plan.sysids)}
        edges = [(index[a], index[b]) for a, b in phase.edges]
        leaders = [index[s] for s in phase.leader_of_team.values()]
        assert check_leader_paths(len(plan.sysids), edges, leaders).ok
        for team, head in phase.leader_of_team.items():
            assert phase.team_of[head] == team
            if head != plan.leader:
                assert len(phase.team_waypoints_enu_m[team]) >= 2


def test_case1_splits_into_two_teams_of_two_and_reforms() -> None:
    mission, config = _load("paper-s3-case1-split.yaml")
    result = plan_mission(config, mission.obstacles)
    assert result.feasible, result.problem
    plan = result.plan
    names = [p.formation for p in plan.phases]
    split = next(p for p in plan.phases if p.formation == "split")
    assert sorted(list(split.team_of.values()).count(t) for t in (0, 1)) == [2, 2]
    assert split.leader_of_team[0] == config.leader
    assert split.leader_of_team[1] != config.leader
    assert names.index("split") < names.index("merged") < len(names) - 1
    assert names[-1] == "diamond"
    _assert_topologies_valid(plan)
    _assert_reaches_goal_in_nominal(plan, config)
    positions = _assert_safe(plan, config, mission.obstacles)
    # The two teams pass the circle on opposite sides (x of the circle's centre is 50).
    s = np.arange(0.0, _path_length(plan), 0.1)
    beside = np.abs(np.asarray(rollout(plan, s))[:, :, 1] - 50.0) < 2.0
    teams = {t: [plan.sysids.index(v) for v, tt in split.team_of.items() if tt == t] for t in (0, 1)}
    x_beside = [positions[: len(s)][beside[:, k], k, 0] for k in (teams[0][0], teams[1][0])]
    assert np.sign(np.mean(x_beside[0]) - 50.0) == -np.sign(np.mean(x_beside[1]) - 50.0)


def test_case2_goes_into_a_line_through_the_gap_and_back() -> None:
    mission, config = _load("paper-s3-case2-gap.yaml")
    result = plan_mission(config, mission.obstacles)
    assert result.feasible, result.problem
    plan = result.plan
    names = [p.formation.split(" stage")[0] for p in plan.phases]
    assert names[0] == "diamond" and "line" in names and names[-1] == "diamond"
    assert "split" not in names
    # diamond → line in at most 5 s, line → diamond in at most 10 s (the paper's figures).
    to_line = [p for p in plan.phases if p.formation.startswith("line")]
    back = [p for p in plan.phases[names.index("line") + 1 :]]
    assert len(to_line) * config.transition_time_s <= 5.0
    assert len(back) * config.transition_time_s <= 10.0
    line = next(p for p in plan.phases if p.formation == "line")
    spacing = sorted(-line.offsets_m[s][0] for s in config.sysids)
    np.testing.assert_allclose(spacing, [0.0, 10.0, 20.0, 30.0])
    _assert_topologies_valid(plan)
    _assert_reaches_goal_in_nominal(plan, config)
    _assert_safe(plan, config, mission.obstacles)


def test_case3_holds_the_line_past_the_wall_then_reforms() -> None:
    mission, config = _load("paper-s3-case3-gap-wall.yaml")
    result = plan_mission(config, mission.obstacles)
    assert result.feasible, result.problem
    plan = result.plan
    names = [p.formation.split(" stage")[0] for p in plan.phases]
    assert "split" not in names
    first_line = names.index("line")
    back = next(p for p in plan.phases[first_line:] if p.formation.startswith("diamond"))
    assert all(n == "line" for n in names[first_line : names.index("diamond", first_line)])
    wall_y = mission.obstacles[2].start_m[1]
    assert back.trigger_enu_m[1] < wall_y  # the leader is past the wall before the diamond returns
    _assert_topologies_valid(plan)
    _assert_reaches_goal_in_nominal(plan, config)
    _assert_safe(plan, config, mission.obstacles)


def test_split_margin_prefers_one_team_on_a_near_tie() -> None:
    mission, config = _load("paper-s3-case1-split.yaml")
    assert "split" in [p.formation for p in plan_mission(config, mission.obstacles).plan.phases]
    # A split that must be 90 % cheaper than the single file is never worth it here.
    cautious = plan_mission(replace(config, split_margin=0.9), mission.obstacles)
    assert cautious.feasible
    assert "split" not in [p.formation for p in cautious.plan.phases]


def test_no_obstacles_keeps_the_nominal_formation() -> None:
    _, config = _load("paper-s3-case1-split.yaml")
    result = plan_mission(config, [])
    assert result.feasible
    assert [p.formation for p in result.plan.phases] == ["diamond"]
    assert len(result.plan.leader_path_enu_m) == 2


def test_enclosed_goal_gives_a_clear_outcome() -> None:
    _, config = _load("paper-s3-case1-split.yaml")
    ring = [
        Circle(center_m=(50 + 8 * np.cos(a), 15 + 8 * np.sin(a)), radius_m=2.5)
        for a in np.linspace(0, 6.2, 12)
    ]
    result = plan_mission(config, ring)
    assert result == PlanResult(plan=None, problem=result.problem)
    assert result.problem.startswith("no feasible path: ")
    assert "leader" in result.problem


def test_goal_inside_an_obstacle_names_it() -> None:
    _, config = _load("paper-s3-case1-split.yaml")
    result = plan_mission(config, [Circle(center_m=(50.0, 16.0), radius_m=3.0)])
    assert not result.feasible
    assert "goal" in result.problem and "obstacle 0" in result.problem


def test_a_goal_where_the_formation_cannot_form_is_refused() -> None:
    _, config = _load("paper-s3-case1-split.yaml")
    # The leader can reach its goal (50, 15), but one diamond slot there, (60, 25), is in a pillar.
    result = plan_mission(config, [Circle(center_m=(60.0, 25.0), radius_m=3.0)])
    assert not result.feasible
    assert result.problem.startswith("no feasible path: ")
    assert "obstacle 0" in result.problem


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"leader": 9}, "leader"),
        ({"nominal_offsets_m": ((0.0, 0.0),)}, "nominal_offsets_m"),
        ({"spacing_m": 1.0}, "spacing_m"),
        ({"cruise_speed_mps": 0.0}, "cruise_speed_mps"),
        ({"cost": "time"}, "cost"),
    ],
)
def test_bad_configuration_is_a_user_error_naming_the_field(change: dict, field: str) -> None:
    _, config = _load("paper-s3-case1-split.yaml")
    with pytest.raises(UserError, match=field):
        plan_mission(replace(config, **change), [])


def test_planner_core_needs_no_middleware() -> None:
    # The core must import with zenoh, pymavlink and matplotlib unavailable (pure, testable alone).
    code = (
        "import sys\n"
        "for name in ('zenoh', 'pymavlink', 'matplotlib'):\n"
        "    sys.modules[name] = None\n"
        "import gcs.core.planner, gcs.core.planner_mission, gcs.core.plan_check\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr


def test_the_leader_path_passes_the_waypoints_in_order() -> None:
    _, config = _load("paper-s3-case1-split.yaml")
    via = ((80.0, 65.0), (80.0, 15.0))
    flat = replace(config, via_enu_m=via, stop_altitudes_m=())  # every stop at the config's altitude
    result = plan_mission(flat, [Circle(center_m=(80.0, 40.0), radius_m=5.0)])
    assert result.feasible, result.problem
    path = np.asarray(result.plan.leader_path_enu_m)[:, :2]
    # Corners are rounded, so the path passes near (not through) a waypoint where it turns.
    gaps = [np.min(np.linalg.norm(path - np.asarray(w), axis=1)) for w in via]
    assert max(gaps) <= config.turn_radius_m
    order = [int(np.argmin(np.linalg.norm(path - np.asarray(w), axis=1))) for w in via]
    assert order == sorted(order)
    np.testing.assert_allclose(path[-1], config.goal_enu_m)
    _assert_safe(result.plan, config, [Circle(center_m=(80.0, 40.0), radius_m=5.0)])
