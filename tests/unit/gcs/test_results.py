"""The metrics' view of a mission file, and the timeline parser."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.core.metrics import merged_windows
from gcs.results.clock_fit import ClockMap
from gcs.results.report import Run, RunSpec, read_timeline, spec_from_mission
from gcs.results.run_info import RunInfo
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


def _run(clocks: dict[int, ClockMap], autopilot: str = "builtin_sitl") -> Run:
    info = RunInfo(clock="gcs", tlog_minus_swarm_us=0, autopilots=dict.fromkeys(clocks, autopilot))
    return Run(Path("."), {}, (), (), RunSpec(disturbances_s=((100.0, 105.0),)), info, clocks)


def test_gusts_of_a_real_time_run_are_placed_on_its_clock_by_the_simulators_vehicles() -> None:
    """The SITL blows a gust at its own clock's 100 s; in real time the swarm clock started long
    before (the host's), so the gust's window must move with the vehicles' fitted clocks (a silenced
    vehicle's fit, off by one sample's latency, does not move the median)."""
    boot = 25_000e6
    clocks = {s: ClockMap(0.0, boot + (20_000.0 if s == 3 else 0.0), 0.0) for s in (1, 2, 3)}
    assert _run(clocks).disturbances_s() == ((25_100.0, 25_105.0),)


def test_gusts_stay_on_the_shared_clock_and_are_not_moved_by_a_real_autopilots_clock() -> None:
    assert _run({}).disturbances_s() == ((100.0, 105.0),)
    assert _run({1: ClockMap(0.0, 9e9, 0.0)}, "ardupilot").disturbances_s() == ((100.0, 105.0),)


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
