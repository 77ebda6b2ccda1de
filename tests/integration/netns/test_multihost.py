"""Scenario 1, shortened, flown by agents on two hosts (network namespaces), in real time, over a
faulty network.

Vehicles 1-2 run on host 1 and 3-4 on host 2, each host one ``swarm-gcs agent`` process in its
own namespace; their zenoh peers (mutual TLS) meet across the lab's bridge, the supervisor on the
machine's side of it. Needs root, iproute2, nftables and TAP devices (skips saying why
otherwise). Judged from the logged telemetry (``metrics.json``), with bounds looser than
lockstep's: real time on a shared machine does not replay. The flights are S1 with a 4 m climb
and a 4 m cruise (the paper's 10 and 10): the same formation, take-off, cruise, stop at the goal
and landing in about 25 s less of real time each (the full S1 is the sweep's,
``benchmarks/netns_sweep.py``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
import yaml

from gcs.run.supervisor import RunResult
from protocols.mission import load_mission
from tests.integration.netns.lab import Lab, Shape
from tests.integration.netns.swarm import StateAges, fly, secured_mission
from tests.scenarios.conftest import MISSIONS

pytestmark = [pytest.mark.integration, pytest.mark.scenario]

GROUPS = [(1, 2), (3, 4)]
S1 = MISSIONS / "paper-s1-diamond.yaml"


def _short_s1(directory: Path) -> Path:
    document = yaml.safe_load(S1.read_text())
    document["reference"]["goal_m"] = [0, 4, 4]
    document["reference"]["climb_altitude_m"] = 4
    path = directory / "s1-short.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def _mission(lab: Lab, tmp_path: Path, groups: list[tuple[int, ...]] = GROUPS) -> Path:
    return secured_mission(_short_s1(tmp_path), tmp_path, lab, groups)


def _fly(lab: Lab, tmp_path: Path, groups: list[tuple[int, ...]] = GROUPS) -> RunResult:
    return fly(_mission(lab, tmp_path, groups), tmp_path / "out", lab, groups)


def _assert_flew_the_formation(result: RunResult) -> None:
    assert result.ok, result.reasons
    assert {o.status for o in result.outcomes.values()} == {"landed"}
    metrics = result.metrics
    assert metrics["formation"]["converged"]
    assert metrics["formation"]["convergence_after_liftoff_s"] <= 5.0
    assert metrics["formation"]["steady_state_rms_m"] <= 0.05
    assert metrics["collisions"]["count"] == 0
    assert metrics["goal"]["error_m"] <= 0.2


def test_s1_across_two_hosts_with_5_percent_loss_holds_the_formation(lab: Lab, tmp_path: Path) -> None:
    lab.shape(Shape(loss_pct=5.0))
    _assert_flew_the_formation(_fly(lab, tmp_path))


def test_s1_across_two_hosts_with_50_ms_delay_and_jitter_keeps_its_limits(
    delayed_lab: Lab, tmp_path: Path
) -> None:
    """50 ms ± 10 ms on everything each host sends (the lab's delay link): the run keeps every
    limit of its verdict (formation error, separation, goal) with nobody taken for lost, and no
    vehicle's newest state on the network was older than ``safety.vehicle_loss_s`` while the swarm
    flew: the age past which an agent flies on no state of that neighbour at all (the loss watch
    drops it). Older than ``safety.neighbour_max_age_s`` (0.5 s; an agent then flies on the
    newest it has, extrapolated at most 0.25 s) it was, 0.45-0.75 s, in most delayed flights
    measured, at once for all four vehicles about 8 s after lift-off; cause not found
    (docs/RESILIENCE.md). Not the loss test's tighter formation bounds: delay costs formation
    error."""
    delayed_lab.shape(Shape(delay_ms=50.0, jitter_ms=10.0))
    mission = _mission(delayed_lab, tmp_path)
    ages = StateAges()
    result = fly(mission, tmp_path / "out", delayed_lab, GROUPS, ages)
    assert result.ok, result.reasons
    assert {o.status for o in result.outcomes.values()} == {"landed"}
    assert result.metrics["formation"]["converged"]
    assert result.metrics["collisions"]["count"] == 0
    worst_s = ages.worst_s(result.metrics["liftoff_s"], result.metrics["flight_end_s"])
    assert set(worst_s) == {1, 2, 3, 4}
    assert max(worst_s.values()) < load_mission(mission).safety.vehicle_loss_s, worst_s


CUT_AFTER_START_S = 7.0  # mid-cruise in real time (the climb takes 4 s, the cruise 8 s)
CUT_S = 3.0


def _cut_host_2_for_a_while(lab: Lab, run_info: Path) -> threading.Thread:
    """Cut host 2 off for ``CUT_S`` of wall time, ``CUT_AFTER_START_S`` after ``run_info`` appears."""

    def partition() -> None:
        deadline = time.monotonic() + 120.0
        while not run_info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(CUT_AFTER_START_S)
        lab.partition({2})
        time.sleep(CUT_S)
        lab.partition(set())

    cutter = threading.Thread(target=partition, daemon=True)
    cutter.start()
    return cutter


def test_a_3_s_partition_between_the_hosts_heals_and_the_swarm_rejoins(lab: Lab, tmp_path: Path) -> None:
    """Host 2 is cut off from host 1 and the supervisor for 3 s mid-cruise, then rejoins.

    A partition looks like a loss from both sides. Before the loss handling's majority rule each
    half flew on alone to the same goal and they collided when the network healed ('Crash: collided
    with vehicle 3'); with the rule alone neither half of an even split was a majority and all four
    landed where they were. Now each half holds (``safety.partition_hold_s``), and when the network
    heals the halves rejoin (docs/RESILIENCE.md): a rejoin epoch with all four vehicles, the swarm
    flown on from the hold to the goal. Judged from the logs: both halves held, the run is ok (every
    limit of its verdict, nobody lost), no collision, the goal reached."""
    cutter = _cut_host_2_for_a_while(lab, tmp_path / "out" / "run" / "run.json")
    result = _fly(lab, tmp_path)
    cutter.join(timeout=10.0)
    causes = [e["cause"] for e in result.metrics["epochs"]]
    assert any(c.startswith("partition") for c in causes), causes  # the supervisor's side held
    rejoin = next(e for e in result.metrics["epochs"] if e["cause"].startswith("rejoin"))
    assert sorted(int(s) for members in rejoin["teams"].values() for s in members) == [1, 2, 3, 4]
    assert result.ok, result.reasons
    assert {o.status for o in result.outcomes.values()} == {"landed"}
    assert result.metrics["collisions"]["count"] == 0
    assert result.metrics["goal"]["error_m"] <= 0.2


def test_a_vehicle_cut_off_alone_holds_and_lands_once_it_hears_the_rest_flew_on(
    lab: Lab, tmp_path: Path
) -> None:
    """Vehicles 1-3 on host 1, vehicle 4 alone on host 2, cut off for 3 s mid-cruise. Host 1's three
    are a majority: they repair the swarm without vehicle 4 and fly on. Vehicle 4, 1 of 4, holds;
    when the network heals it hears the others flying, not holding, and lands where it is (its slot
    is gone). The run fails naming vehicle 4, with no collision and the goal reached."""
    cutter = _cut_host_2_for_a_while(lab, tmp_path / "out" / "run" / "run.json")
    result = _fly(lab, tmp_path, [(1, 2, 3), (4,)])
    cutter.join(timeout=10.0)
    assert result.lost == (4,), result.reasons
    assert not result.ok
    assert {result.outcomes[s].status for s in (1, 2, 3)} == {"landed"}, result.outcomes
    alone = result.outcomes[4]
    assert alone.status == "lost" and "flew on without it" in alone.reason, alone
    assert result.metrics["collisions"]["count"] == 0
    assert result.metrics["goal"]["error_m"] <= 0.2
