"""The I/O-free execution of a plan's phases (gcs.flight.switching), and `swarm-gcs check` running
the planner."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.cli.main import main
from gcs.core.metrics import Epoch
from gcs.core.plan_epochs import formation_epoch
from gcs.core.polyline import Polyline
from gcs.flight.plan import flight_plan
from gcs.flight.switching import REFORM_AT_GOAL_S, PhaseSchedule, check_epoch_topology, mission_plan
from protocols.errors import UserError
from protocols.mission import Mission, load_mission

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
START_US = 5_000_000


def _mission(name: str) -> Mission:
    return load_mission(MISSIONS / f"{name}.yaml")


def _schedule(name: str) -> PhaseSchedule:
    mission = _mission(name)
    plan = mission_plan(mission)
    assert plan is not None
    return PhaseSchedule.build(mission, plan, START_US)


@pytest.fixture(scope="module")
def gap() -> PhaseSchedule:
    return _schedule("paper-s3-case2-gap")


@pytest.fixture(scope="module")
def split() -> PhaseSchedule:
    return _schedule("paper-s3-case1-split")


def _blocked_mission(tmp_path: Path) -> Path:
    """Case 2 with the goal boxed in by four walls: no way to it."""
    document = yaml.safe_load((MISSIONS / "paper-s3-case2-gap.yaml").read_text())
    corners = [(25, 5), (75, 5), (75, 55), (25, 55)]
    for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
        document["obstacles"].append({"kind": "segment", "start_m": a, "end_m": b, "thickness_m": 0.2})
    path = tmp_path / "blocked.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def test_no_obstacles_means_no_plan() -> None:
    assert mission_plan(_mission("paper-s1-diamond")) is None


def test_an_unsolvable_field_is_refused_with_the_planners_sentence(tmp_path: Path) -> None:
    path = _blocked_mission(tmp_path)
    with pytest.raises(UserError, match=r"blocked\.yaml: no feasible path: "):
        mission_plan(load_mission(path), str(path))


def test_check_prints_no_feasible_path_before_take_off(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check", str(_blocked_mission(tmp_path))]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "no feasible path: " in captured.err
    assert "Traceback" not in captured.err


def test_check_prints_the_planned_phases(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(MISSIONS / "paper-s3-case2-gap.yaml")]) == 0
    assert "plan: diamond -> line -> diamond" in capsys.readouterr().out


def test_the_leader_flies_the_planned_path(split: PhaseSchedule) -> None:
    plan = split.plan
    flight = split.flight
    assert np.allclose(flight.cruise.end_pos_enu_m, plan.leader_path_enu_m[-1])
    for t_us in range(flight.start_t_us, flight.land_t_us, 1_000_000):
        xy = flight.reference_at(t_us).pos_enu_m[:2]
        path = Polyline.through(np.asarray(plan.leader_path_enu_m)[:, :2])
        nearest = path.at(np.linspace(0.0, path.length_m, 20_000))
        assert np.min(np.linalg.norm(nearest - xy, axis=1)) < 0.01


def test_switch_steps_follow_the_triggers(gap: PhaseSchedule) -> None:
    switches = gap.switch_t_us
    assert switches[0] == START_US
    assert list(switches) == sorted(set(switches))
    assert all((t - START_US) % gap.period_us == 0 for t in switches)
    # The line triggers at 0: it starts as the path does, after the climb.
    assert gap.plan.phases[1].trigger_s_m == 0.0
    assert switches[1] == gap.path_start_t_us > START_US
    assert gap.flight.reference_at(gap.path_start_t_us).pos_enu_m[2] == pytest.approx(gap.plan.altitude_m)
    for phase, t_us in zip(gap.plan.phases[1:], switches[1:], strict=True):
        assert gap.arc_at(t_us) >= phase.trigger_s_m - 1e-9
        assert gap.arc_at(t_us - gap.period_us) < phase.trigger_s_m or t_us == gap.path_start_t_us
    assert switches[-1] < gap.flight.land_t_us


def test_progress_grows_and_reaches_the_end_of_the_path(gap: PhaseSchedule) -> None:
    assert np.all(np.diff(gap.arc_m) >= 0.0)
    length = Polyline.through(np.asarray(gap.plan.leader_path_enu_m)[:, :2]).length_m
    end_us = round(gap.flight.cruise.end_s * 1e6)
    assert gap.arc_at(end_us) == pytest.approx(length, abs=1e-3)
    assert gap.arc_at(0) == 0.0


def test_a_switch_blends_from_the_old_slots_to_the_new(gap: PhaseSchedule) -> None:
    diamond, line = gap.epoch(0), gap.epoch(1)
    t_switch = gap.switch_t_us[1]
    at_switch = gap.offsets_at(1, t_switch)
    for sysid, offset in diamond.offsets_enu_m.items():
        assert at_switch.offsets_m[sysid] == pytest.approx(offset, abs=1e-9)
        assert at_switch.rates_mps[sysid] == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)
    # The change is clocked by the leader's travel: done once it has flown one transition (from a
    # standing start that takes longer than the transition time).
    settled_us = _settled_us(gap, 1)
    assert settled_us > t_switch + round(1e6 * gap.plan.transition_m / gap.plan.cruise_speed_mps)
    settled = gap.offsets_at(1, settled_us)
    before = gap.offsets_at(1, settled_us - 20 * gap.period_us)
    assert any(before.offsets_m[s] != pytest.approx(settled.offsets_m[s], abs=1e-3) for s in line.team_of)
    for sysid, offset in line.offsets_enu_m.items():
        assert settled.offsets_m[sysid] == pytest.approx(offset, abs=1e-6)
        assert settled.rates_mps[sysid] == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    middle = gap.offsets_at(1, (t_switch + settled_us) // 2 // gap.period_us * gap.period_us)
    moved = [
        np.linalg.norm(np.subtract(middle.offsets_m[s], diamond.offsets_enu_m[s])) for s in diamond.team_of
    ]
    assert max(moved) > 1.0


def test_offset_rates_are_the_derivative_of_the_offsets(gap: PhaseSchedule) -> None:
    t_us = gap.switch_t_us[1] + 2_000_000
    now, later = gap.offsets_at(1, t_us), gap.offsets_at(1, t_us + gap.period_us)
    for sysid, rate in now.rates_mps.items():
        step = np.subtract(later.offsets_m[sysid], now.offsets_m[sysid]) / (gap.period_us / 1e6)
        assert rate == pytest.approx(tuple(step), abs=1e-9)


def test_case_1_splits_into_two_teams_of_two_each_with_a_leader(split: PhaseSchedule) -> None:
    epoch = split.epoch(1)
    teams = {team: sorted(s for s, t in epoch.team_of.items() if t == team) for team in epoch.leader_of_team}
    assert sorted(len(members) for members in teams.values()) == [2, 2]
    for team, members in teams.items():
        assert epoch.leader_of_team[team] in members
    assert len(split.epoch(len(split.switch_t_us) - 1).leader_of_team) == 1


def test_a_new_team_leader_tracks_its_teams_waypoints_in_step_with_the_swarm(
    split: PhaseSchedule,
) -> None:
    epoch = split.epoch(1)
    team, head = next((t, s) for t, s in epoch.leader_of_team.items() if t != 0)
    assert head != split.plan.leader
    t_switch, t_merge = split.switch_t_us[1], split.switch_t_us[2]
    # It starts from its slot of the previous phase and flies its team's path...
    start = split.team_reference_at(head, t_switch)
    leader_at_switch = split.flight.reference_at(t_switch).pos_enu_m[:2]
    assert start.pos_enu_m[:2] == pytest.approx(
        np.add(split.epoch(0).offsets_enu_m[head][:2], leader_at_switch)
    )
    team_path = Polyline.through(np.asarray(epoch.team_waypoints_enu_m[team])[:, :2])
    on_path = team_path.at(np.linspace(0.0, team_path.length_m, 20_000))
    settled = _settled_us(split, 1)
    for t_us in range(settled, t_merge, 500_000):
        sample = split.team_reference_at(head, t_us)
        assert np.min(np.linalg.norm(on_path - sample.pos_enu_m[:2], axis=1)) < 5e-3  # the grid is 2.5 mm
        assert sample.pos_enu_m[2] == split.plan.altitude_m
        # ...as far along it as the swarm leader is along its own (the plan's common progress).
        along = np.linalg.norm(on_path - sample.pos_enu_m[:2], axis=1).argmin() / 20_000 * team_path.length_m
        assert along == pytest.approx(split.arc_at(t_us) - split.plan.phases[1].trigger_s_m, abs=0.01)
    # Its velocity is the rate of its position.
    t_us = settled + 3_000_000
    a, b = split.team_reference_at(head, t_us), split.team_reference_at(head, t_us + split.period_us)
    assert a.vel_enu_mps[:2] == pytest.approx((b.pos_enu_m[:2] - a.pos_enu_m[:2]) / 0.02, abs=0.05)


def test_a_topology_without_a_path_to_a_leader_is_refused(gap: PhaseSchedule) -> None:
    epoch = gap.epoch(1)
    check_epoch_topology(epoch)
    # Without the leader's edges (the file's head), every other vehicle is cut off from it.
    cut = dataclasses.replace(epoch, edges=tuple(e for e in epoch.edges if 1 not in e))
    with pytest.raises(UserError, match=r"vehicles \[2, 3, 4\] have no path"):
        check_epoch_topology(cut)


def test_epochs_are_the_plans_phases(gap: PhaseSchedule) -> None:
    for k, t_us in enumerate(gap.switch_t_us):
        assert gap.epoch(k) == formation_epoch(gap.plan, k, t_us)


def test_a_mission_without_obstacles_keeps_its_reference() -> None:
    mission = _mission("paper-s1-diamond")
    flight = flight_plan(mission, START_US)
    assert np.allclose(flight.cruise.end_pos_enu_m, mission.reference.points_m()[-1])


def test_moving_slots_are_logged_for_the_metrics(split: PhaseSchedule, gap: PhaseSchedule) -> None:
    assert gap.offsets_track(0) is None  # fixed ENU slots
    index = 1  # the split: team 1 follows its leader in single file
    track = split.offsets_track(index)
    assert track is not None
    epoch = split.epoch(index)
    assert track["t_s"][0] == pytest.approx(_settled_us(split, index) / 1e6)
    assert track["t_s"][0] >= (split.switch_t_us[index] + 5_000_000) / 1e6
    assert track["t_s"][-1] < split.switch_t_us[index + 1] / 1e6
    assert track["offsets_enu_m"]["3"][0] == pytest.approx(list(epoch.offsets_enu_m[3]), abs=1e-6)
    # Past the kink of its team's path the trailing slot has turned with the path.
    assert np.linalg.norm(np.subtract(track["offsets_enu_m"]["3"][-1], epoch.offsets_enu_m[3])) > 0.5
    metrics_epoch = Epoch(
        t_s=epoch.switch_t_us / 1e6,
        epoch=index,
        formation=epoch.formation,
        offsets_enu_m=epoch.offsets_enu_m,
        team_of=epoch.team_of,
        leader_of_team=epoch.leader_of_team,
        offsets_track=(
            np.asarray(track["t_s"]),
            {int(k): np.asarray(v) for k, v in track["offsets_enu_m"].items()},
        ),
    )
    times = np.array([epoch.switch_t_us / 1e6, track["t_s"][-1], track["t_s"][-1] + 100.0])
    slots = metrics_epoch.offsets_at(3, times)
    assert slots[0] == pytest.approx(epoch.offsets_enu_m[3])  # held before the track
    assert slots[1] == pytest.approx(track["offsets_enu_m"]["3"][-1])
    assert slots[2] == pytest.approx(track["offsets_enu_m"]["3"][-1])  # and after it


def _settled_us(schedule: PhaseSchedule, index: int) -> int:
    """The step at which phase ``index``'s change is done: the leader has flown one transition past
    its trigger (the change is clocked by the leader's travel)."""
    done = schedule.plan.phases[index].trigger_s_m + schedule.plan.transition_m
    return START_US + int(np.argmax(schedule.arc_m >= done - 1e-9)) * schedule.period_us


@pytest.mark.parametrize("name", ["gap", "split"])
def test_the_descent_waits_for_the_last_formation_to_settle(
    name: str, request: pytest.FixtureRequest
) -> None:
    """The reference rests at the goal REFORM_AT_GOAL_S after the last transition is over, so the
    re-formed formation can converge and hold before anyone descends."""
    schedule: PhaseSchedule = request.getfixturevalue(name)
    last = len(schedule.plan.phases) - 1
    assert schedule.flight.land_t_us - schedule.settled_t_us(last) >= REFORM_AT_GOAL_S * 1e6
