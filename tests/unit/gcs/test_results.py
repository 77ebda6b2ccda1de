"""The metrics' view of a mission file, and the timeline parser."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.core.metrics import merged_windows
from gcs.results.report import read_timeline, spec_from_mission
from protocols.errors import UserError
from protocols.mission import load_mission

MISSIONS = Path(__file__).resolve().parents[3] / "missions"


def test_the_wind_mission_gives_goal_path_and_one_merged_gust_window() -> None:
    mission = load_mission(MISSIONS / "paper-s2-wind.yaml")
    spec = spec_from_mission(mission)
    assert spec.goal_enu_m == tuple(mission.reference.points_m()[-1])
    gusts = sorted((g.start_s, g.end_s) for g in mission.wind.gusts)
    assert spec.disturbances_s == ((gusts[0][0], max(g[1] for g in gusts)),)
    start = mission.vehicle(mission.leader_ids()[0]).initial_position_m
    assert spec.leader_path_enu_m[0] == tuple(start)
    assert spec.leader_path_enu_m[-1] == spec.goal_enu_m
    assert set(spec.max_thrust_n) == set(mission.system_ids())


def test_an_obstacle_mission_carries_its_obstacles_and_margins() -> None:
    mission = load_mission(MISSIONS / "paper-s3-case2-gap.yaml")
    spec = spec_from_mission(mission)
    assert spec.obstacles == tuple(mission.obstacles)
    assert spec.obstacle_margin_m == mission.safety.obstacle_margin_m
    assert spec.min_separation_m == mission.safety.min_separation_m


@pytest.mark.parametrize(
    ("windows", "merged"),
    [
        ([], ()),
        ([(20.0, 22.5), (22.5, 25.0)], ((20.0, 25.0),)),
        ([(5.0, 6.0), (1.0, 2.0), (1.5, 3.0)], ((1.0, 3.0), (5.0, 6.0))),
    ],
)
def test_touching_windows_merge(windows: list, merged: tuple) -> None:
    assert merged_windows(windows) == merged


def test_timeline_sorts_epochs_and_phases_and_ignores_extra_keys(tmp_path: Path) -> None:
    path = tmp_path / "epochs.jsonl"
    path.write_text(
        '{"time_us": 9000000, "phase": "land"}\n\n'
        '{"time_us": 4000000, "epoch": 1, "formation": "line", "offsets_enu_m": {"2": [0, -2, 0]},'
        ' "team_of": {"1": 0, "2": 0}, "leader_of_team": {"0": 1}, "cause": "gap", "edges": [[1, 2]]}\n'
        '{"time_us": 1000000, "epoch": 0, "formation": "diamond", "offsets_enu_m": {"2": [-2, -2, 0]},'
        ' "team_of": {"1": 0, "2": 0}, "leader_of_team": {"0": 1}}\n',
        encoding="utf-8",
    )
    epochs, phases = read_timeline(path)
    assert [(e.t_s, e.formation, e.cause) for e in epochs] == [(1.0, "diamond", ""), (4.0, "line", "gap")]
    assert epochs[1].offsets_enu_m == {2: (0.0, -2.0, 0.0)}
    assert epochs[1].leader_of(2) == 1
    assert epochs[1].leader_of(1) is None
    assert phases == ((9.0, "land"),)
    assert read_timeline(tmp_path / "absent.jsonl") == ((), ())


def test_a_broken_timeline_line_names_the_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "epochs.jsonl"
    path.write_text('{"time_us": 0, "phase": "takeoff"}\nnot json\n', encoding="utf-8")
    with pytest.raises(UserError, match=r"epochs\.jsonl, line 2"):
        read_timeline(path)
