"""The swarm flies on when vehicles are lost (docs/RESILIENCE.md), over the real path: the SITL
subprocess silences a vehicle at a simulated time (the mission's ``faults``, a dead radio), the
agents notice it in simulated time, elect, repair and fly on, in lockstep.

Every figure is taken from the logs (``metrics.json`` and the tlogs through
:mod:`gcs.results.report`), never from what a controller believed: when the lost vehicle was last
heard (its tlog), when the repaired epoch took effect (the timeline), the largest follower error
from the loss to the landing, how long after the repair the formation was back under 0.1 m for
good (``converged_at_s``), and the goal error of the leader at the end.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.core import metrics
from gcs.results.report import load_run
from gcs.run.supervisor import RunResult, Supervisor
from tests.scenarios.conftest import MISSIONS, Flight, assert_passed_safely

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

HERE = Path(__file__).resolve().parent
S1 = MISSIONS / "paper-s1-diamond.yaml"
NOTICE_S = 0.4 + 0.02  # safety.vehicle_loss_s, and the step the grace period costs
RE_ELECT_S = 1.0  # the target: a new leader within 1 s of the loss being noticed
RECOVER_S = 5.0  # the target: back under 0.1 m within 5 s
FROZEN_S = 3.0  # wall time the simulator is held up for, longer than every wall-clock timeout


@dataclass(frozen=True)
class LossFigures:
    """One loss as the logs show it (seconds of the run's clock, metres)."""

    sysid: int
    last_heard_s: float
    repaired_s: float
    leaders: dict[str, int]
    peak_m: float
    recovered_s: float | None

    @property
    def re_elect_s(self) -> float:
        return self.repaired_s - self.last_heard_s


def _silenced(name: str, source: Path, tmp: Path, faults: list[tuple[str, float]]) -> Path:
    """A copy of mission ``source`` whose ``faults`` silence each (vehicle, simulated time)."""
    document = yaml.safe_load(source.read_text())
    document["faults"] = [{"vehicle": v, "silent_at_s": t} for v, t in faults]
    document["outputs"]["plots"] = False
    target = tmp / f"{name}.yaml"
    target.write_text(yaml.safe_dump(document))
    return target


def _losses(run: RunResult) -> list[LossFigures]:
    """Every loss of the run, from its logs."""
    logged = load_run(run.out_dir)
    track = logged.track()
    errors = metrics.formation_errors(track, logged.epochs, logged.spec.rotate_with_heading)
    worst = errors.worst_m()
    entries = {e["epoch"]: e for e in run.metrics["epochs"]}
    figures = []
    for entry in run.metrics["epochs"]:
        if not entry["cause"].startswith("vehicle loss"):
            continue
        before = next(e for e in reversed(run.metrics["epochs"]) if e["start_s"] < entry["start_s"])
        gone = sorted(set(_members(before)) - set(_members(entry)))
        for sysid in gone:
            heard = float(logged.vehicles[sysid].t_s[-1])
            window = (track.t_s >= heard) & (track.t_s <= entry["end_s"])
            converged = entries[entry["epoch"]]["converged_at_s"]
            figures.append(
                LossFigures(
                    sysid,
                    heard,
                    entry["start_s"],
                    {k: int(v) for k, v in entry["leaders"].items()},
                    float(np.nanmax(worst[window])) if np.isfinite(worst[window]).any() else 0.0,
                    None if converged is None else converged - entry["start_s"],
                )
            )
    return figures


def _members(epoch: dict) -> list[int]:
    return [int(s) for members in epoch["teams"].values() for s in members]


def _report(label: str, run: RunResult) -> list[LossFigures]:
    figures = _losses(run)
    for f in figures:
        print(
            f"\n{label}: vehicle {f.sysid} last heard t={f.last_heard_s:.2f} s, repaired "
            f"t={f.repaired_s:.2f} s (re-elect {f.re_elect_s:.2f} s after its last message), leaders "
            f"{f.leaders}, peak follower error {f.peak_m:.3f} m, back under 0.1 m {f.recovered_s} s "
            "after the repair; goal error "
            f"{run.metrics['goal']['error_m']:.4f} m (leader {run.metrics['goal']['leader']})"
        )
    return figures


def _flew_on(run: RunResult, lost: tuple[int, ...]) -> None:
    """The run lost exactly ``lost``, says so, and every survivor flew the mission and landed; every
    other limit held (the verdict's reasons are the losses and the lost vehicles' own ends)."""
    assert run.lost == lost, run.reasons
    assert not run.ok
    survivors = set(run.outcomes) - set(lost)
    for sysid in survivors:
        assert run.outcomes[sysid].status == "landed", run.outcomes[sysid]
    loss_lines = [r for r in run.reasons if r.startswith("vehicle loss:")]
    assert len(loss_lines) == len(lost), run.reasons
    own_ends = {run.outcomes[s].reason for s in lost}
    assert set(run.reasons) - set(loss_lines) <= own_ends, run.reasons
    assert run.metrics["collisions"]["count"] == 0
    assert run.metrics["separation"]["min_m"] >= run.metrics["separation"]["required_m"]


def _within_targets(figures: list[LossFigures]) -> None:
    for f in figures:
        assert f.re_elect_s <= NOTICE_S + RE_ELECT_S, f
        assert f.recovered_s is not None and f.recovered_s <= RECOVER_S, f


@pytest.fixture(scope="module")
def s1_leader(fly: Flight, tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    return fly(_silenced("s1-leader", S1, tmp_path_factory.mktemp("m"), [("L", 20.0)]))


@pytest.fixture(scope="module")
def nine_leader(fly: Flight, tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    source = HERE / "missions" / "nine-v-nearest2.yaml"
    return fly(_silenced("nine-leader", source, tmp_path_factory.mktemp("m"), [("V1", 12.0)]))


@pytest.fixture(scope="module")
def s1_follower_then_leader(tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    """Two losses in one S1 flight, after the simulator itself was held up (SIGSTOP) for 3 s of
    wall time at 10 s: lockstep waits for it, and nobody is found lost (before, every agent's
    2 s wall-clock timeouts ended the run as lost links)."""
    faults = [("F2", 16.0), ("L", 24.0)]
    mission = _silenced("s1-two", S1, tmp_path_factory.mktemp("m"), faults)
    frozen: list[float] = []
    supervisor: Supervisor | None = None

    def freeze_the_simulator_once(sim_t_s: float) -> None:
        assert supervisor is not None and supervisor.sitl is not None
        if sim_t_s > 10.0 and not frozen:
            pid = supervisor.sitl.process.pid
            os.kill(pid, signal.SIGSTOP)
            frozen.append(time.monotonic())
            threading.Timer(FROZEN_S, os.kill, (pid, signal.SIGCONT)).start()

    supervisor = Supervisor(mission, tmp_path_factory.mktemp("run"), on_progress=freeze_the_simulator_once)
    result = supervisor.run()
    assert frozen
    return result


@pytest.fixture(scope="module")
def s3_team_leader(fly: Flight, tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    # Case 1 splits at t=15.5 s into team 0 (F1 leading F4) and team 1 (F2 leading F3), which
    # re-merge at t=87 s: F2 is silenced in the middle of the split.
    return fly(
        _silenced(
            "s3-team", MISSIONS / "paper-s3-case1-split.yaml", tmp_path_factory.mktemp("m"), [("F2", 40.0)]
        )
    )


def test_leader_silenced_mid_cruise_in_s1(s1_leader: RunResult) -> None:
    _flew_on(s1_leader, (1,))
    (loss,) = _report("S1, leader silenced at 20 s", s1_leader)
    assert loss.leaders == {"0": 2}  # F1: one hop from L in the complete graph, lowest id
    _within_targets([loss])
    assert s1_leader.metrics["goal"]["leader"] == 2
    assert s1_leader.metrics["goal"]["error_m"] <= 0.2  # the goal reached (8.8 m short before)


def test_leader_silenced_mid_cruise_in_a_sparse_nine_vehicle_v(nine_leader: RunResult) -> None:
    _flew_on(nine_leader, (1,))
    (loss,) = _report("nine-vehicle V, nearest_k 2, leader silenced at 12 s", nine_leader)
    assert loss.leaders == {"0": 2}
    _within_targets([loss])
    assert nine_leader.metrics["goal"]["error_m"] <= 0.2


def test_a_follower_and_then_the_leader_silenced_in_one_flight(s1_follower_then_leader: RunResult) -> None:
    run = s1_follower_then_leader
    _flew_on(run, (3, 1))
    follower, leader = _report("S1, simulator frozen 3 s at 10 s, F2 silenced at 16 s, L at 24 s", run)
    assert (follower.sysid, follower.leaders) == (3, {"0": 1})  # a follower: the leader stays
    assert (leader.sysid, leader.leaders) == (1, {"0": 2})
    _within_targets([follower, leader])
    assert run.metrics["goal"]["leader"] == 2 and run.metrics["goal"]["error_m"] <= 0.2


def test_a_team_leader_lost_during_a_split_is_succeeded_within_its_team(s3_team_leader: RunResult) -> None:
    run = s3_team_leader
    _flew_on(run, (2,))
    (loss,) = _report("S3 case 1, team 1's leader F2 silenced at 40 s, in the split", run)
    repaired = next(e for e in run.metrics["epochs"] if e["cause"].startswith("vehicle loss"))
    assert repaired["teams"] == {"0": [1, 4], "1": [3]} and loss.leaders == {"0": 1, "1": 3}
    assert loss.re_elect_s <= NOTICE_S + RE_ELECT_S
    assert_passed_safely(run.metrics, 0.5)
    assert run.metrics["epochs"][-1]["formation"] == "diamond"


def test_half_the_swarm_silenced_at_once_holds_for_the_rest_then_lands(
    fly: Flight, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """F2 and F3 silenced at the same step: 2 of 4 left, no majority (a network partition looks so
    from its small side). L and F1 hold in the air for ``safety.partition_hold_s`` (3 s here) for
    the others to be heard again; nobody is, so they descend together and land. The run fails,
    saying why, with nothing collided."""
    mission = _silenced("s1-half", S1, tmp_path_factory.mktemp("m"), [("F2", 20.0), ("F3", 20.0)])
    document = yaml.safe_load(mission.read_text())
    document["safety"]["partition_hold_s"] = 3.0
    mission.write_text(yaml.safe_dump(document))
    run = fly(mission)
    assert not run.ok
    held = {s: o for s, o in run.outcomes.items() if s in (1, 2)}
    assert {o.status for o in held.values()} == {"held"}, run.outcomes
    assert all("partition: 2 of the 4 vehicles flying are left" in o.reason for o in held.values())
    assert all("not heard holding again within 3 s" in o.reason for o in held.values())
    hold = next(e for e in run.metrics["epochs"] if e["cause"].startswith("partition"))
    assert _members(hold) == [1, 2]
    # The hold began once the silence had been noticed, and lasted the partition hold.
    assert 20.0 + NOTICE_S <= hold["start_s"] <= 20.0 + NOTICE_S + RE_ELECT_S
    logged = load_run(run.out_dir)
    for sysid in (1, 2):
        vehicle = logged.vehicles[sysid]
        during = (vehicle.t_s >= hold["start_s"] + 1.5) & (vehicle.t_s <= hold["start_s"] + 3.0)
        speed = np.linalg.norm(vehicle.vel_enu_mps[during], axis=1)
        assert float(speed.max()) < 0.1, (sysid, float(speed.max()))  # braked to rest, held still
    assert run.metrics["collisions"]["count"] == 0
    assert run.metrics["separation"]["min_m"] >= run.metrics["separation"]["required_m"]
