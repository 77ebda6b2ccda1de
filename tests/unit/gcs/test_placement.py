"""Metrics of real autopilots: own clocks and own local frames, judged on the swarm clock in the mission
frame (run.json), from synthetic tlogs whose true formation error is known."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gcs.core import metrics
from gcs.results.collisions import is_collision
from gcs.results.logs import tlog_path
from gcs.results.placement import common_grid_s
from gcs.results.report import RunSpec, compute_metrics, load_run, metrics_json
from gcs.results.run_info import AgentResult, RunInfo, write_outcomes, write_run_info
from protocols.errors import UserError
from protocols.frames import GeoPoint
from tests.unit.gcs import results_synthetic as synthetic

TLOG_MINUS_SWARM_US = 1_765_000_000_000_000  # the GCS stamps records with the wall clock
ORIGIN = GeoPoint(43.5453, 1.3675, 160.0)
DURATION_S = 20.0
FOLLOWER = {2: synthetic.OFFSETS[2]}


def _arrival(rng: np.random.Generator) -> synthetic.Callable[[float], int]:
    """Record stamps: the swarm time a sample is taken at, plus 1 ms and an exponential jitter."""
    return lambda t_s: TLOG_MINUS_SWARM_US + round(t_s * 1e6 + 1000 + rng.exponential(4000.0))


def _real_run(run_dir: Path, info: RunInfo | None) -> Path:
    """Leader 1 and follower 2 of the decaying diamond, flown by autopilots with their own clocks
    (vehicle 1's 3 s ahead of the swarm clock, vehicle 2's 15 s ahead and 100 ppm fast, its samples
    7 ms later in each step) and local frames (both report (0, 0, 0) at their start, 3 m apart);
    GLOBAL_POSITION_INT true."""
    rng = np.random.default_rng(5)
    clocks = {1: (lambda t: 3.0 + t, 0.0), 2: (lambda t: (15.0 + t) * (1.0 + 100e-6), 0.007)}
    for sysid, (boot_s, phase_s) in clocks.items():
        autopilot = synthetic.RealAutopilot(
            boot_s=boot_s,
            record_us=_arrival(rng),
            sample_time_s=lambda t, phase_s=phase_s: t + phase_s + rng.uniform(0.0, 0.004),
            local_origin_enu_m=tuple(synthetic.diamond(sysid, 0.0)),
            geodetic_origin=ORIGIN,
        )
        synthetic.write_vehicle_log(
            tlog_path(run_dir, sysid),
            sysid,
            lambda t, s=sysid: synthetic.diamond(s, t),
            duration_s=DURATION_S,
            events={1.0: "SIM Hit ground at 0.3 m/s", 9.0: "SIM Hit ground at 2.4 m/s"} if sysid == 2 else {},
            autopilot=autopilot,
        )
    epoch = synthetic.epoch_record(0, 0, "pair", FOLLOWER, "start")
    (run_dir / "epochs.jsonl").write_text(json.dumps(epoch) + "\n", encoding="utf-8")
    if info is not None:
        write_run_info(run_dir, info)
    return run_dir


REAL = RunInfo(
    clock="gcs",
    tlog_minus_swarm_us=TLOG_MINUS_SWARM_US,
    positions="global",
    origin=ORIGIN,
    energy=None,
    autopilots={1: "ardupilot", 2: "ardupilot"},
)


@pytest.fixture(scope="module")
def real_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _real_run(tmp_path_factory.mktemp("real"), REAL)


def _error_from_truth_m(run_dir: Path) -> float:
    """Largest distance of the measured formation error from the true one over the flight from 0.1 s to
    18 s (infinite where the metrics find no error: the vehicles' times do not overlap)."""
    run = load_run(run_dir, RunSpec())
    errors = metrics.formation_errors(run.track(), run.epochs, rotate_with_heading=False)
    flight = (errors.t_s >= 0.1) & (errors.t_s < 18.0)
    follower = errors.error_enu_m[errors.sysids.index(2), flight]
    truth = np.array([synthetic.follower_error(t) for t in errors.t_s[flight]])
    distance = np.linalg.norm(follower - truth, axis=-1)
    return float(np.max(np.where(np.isfinite(distance), distance, np.inf))) if distance.size else np.inf


def test_the_formation_error_is_the_true_one_on_the_swarm_clock_in_the_mission_frame(real_run: Path) -> None:
    # GLOBAL_POSITION_INT's 1e-7 degree is 8 mm of longitude here: the error is true to that.
    assert _error_from_truth_m(real_run) < 0.012
    values = json.loads(metrics_json(compute_metrics(load_run(real_run, RunSpec()))))
    (epoch,) = values["epochs"]
    assert epoch["convergence_time_s"] == pytest.approx(synthetic.EXPECTED_CONVERGENCE_S, abs=0.15)
    clocks = values["sources"]["vehicle_clocks"]
    # They booted 3 s and 15 s before the swarm clock's zero (the 1 ms latency stays in); vehicle 2's
    # clock runs 100 ppm fast, so swarm minus vehicle time falls 100 µs a second.
    assert clocks["1"]["boot_at_swarm_s"] == pytest.approx(-3.0 + 0.001, abs=0.001)
    assert clocks["2"]["boot_at_swarm_s"] == pytest.approx(-15.0 + 0.001, abs=0.001)
    assert clocks["1"]["drift_ppm"] == pytest.approx(0.0, abs=30.0)
    assert clocks["2"]["drift_ppm"] == pytest.approx(-100.0, abs=30.0)


def test_the_same_logs_read_naively_are_metres_and_seconds_off(real_run: Path, tmp_path: Path) -> None:
    """What the metrics would say if they took time_boot as one clock and LOCAL_POSITION_NED as the
    mission frame: the test above would fail."""
    naive = tmp_path / "naive"
    naive.mkdir()
    for name in ("vehicle-1.tlog", "vehicle-2.tlog", "epochs.jsonl"):
        (naive / name).write_bytes((real_run / name).read_bytes())
    assert _error_from_truth_m(naive) > 2.0


@pytest.mark.parametrize("positions", ["local", "global"])
def test_each_correction_alone_still_leaves_the_other_error(tmp_path: Path, positions: str) -> None:
    """The swarm clock with local frames is 3 m off; global positions on vehicle clocks 15 s off."""
    info = (
        RunInfo(clock="gcs", tlog_minus_swarm_us=TLOG_MINUS_SWARM_US)
        if positions == "local"
        else RunInfo(positions="global", origin=ORIGIN)
    )
    assert _error_from_truth_m(_real_run(tmp_path, info)) > 1.0


def test_a_hard_touchdown_is_a_collision_a_gentle_one_is_not(real_run: Path) -> None:
    values = json.loads(metrics_json(compute_metrics(load_run(real_run, RunSpec()))))
    assert values["collisions"]["count"] == 1
    (event,) = values["collisions"]["events"]
    assert (event["sysid"], event["text"]) == (2, "SIM Hit ground at 2.4 m/s")
    assert event["t_s"] == pytest.approx(9.0, abs=0.05)  # on the swarm clock, not vehicle 2's 24 s
    strict = json.loads(
        metrics_json(compute_metrics(load_run(real_run, RunSpec(max_touchdown_speed_mps=0.2))))
    )
    assert strict["collisions"]["count"] == 2


def test_energy_is_null_with_a_reason_where_the_pwm_mapping_is_unknown(real_run: Path) -> None:
    values = json.loads(metrics_json(compute_metrics(load_run(real_run, RunSpec()))))
    assert values["energy"] is None
    assert "ardupilot" in values["unavailable"]["energy"]
    assert values["sources"]["energy"] is None


def test_every_agent_outcome_is_in_the_metrics(tmp_path: Path) -> None:
    run_dir = _real_run(tmp_path, REAL)
    assert json.loads(metrics_json(compute_metrics(load_run(run_dir, RunSpec()))))["agents"] is None
    write_outcomes(
        run_dir,
        {
            1: AgentResult("landed", "mission flown", True),
            2: AgentResult("link_lost", "vehicle 2: no telemetry for 2.0 s", False),
        },
    )
    agents = json.loads(metrics_json(compute_metrics(load_run(run_dir, RunSpec()))))["agents"]
    assert agents == {
        "1": {"status": "landed", "reason": "mission flown", "landed": True},
        "2": {"status": "link_lost", "reason": "vehicle 2: no telemetry for 2.0 s", "landed": False},
    }


def test_a_damaged_log_cannot_be_placed_on_the_gcs_clock(tmp_path: Path) -> None:
    run_dir = _real_run(tmp_path, REAL)
    path = tlog_path(run_dir, 2)
    data = path.read_bytes()
    path.write_bytes(data[:500] + b"\x00\x17" + data[500:])
    with pytest.raises(UserError, match=r"vehicle-2\.tlog: the log is damaged"):
        load_run(run_dir, RunSpec())


def test_the_lockstep_grid_is_the_union_and_the_swarm_grid_is_regular() -> None:
    times = [np.array([0.0, 0.02, 0.04]), np.array([0.007, 0.027, 0.047, 0.067])]
    np.testing.assert_array_equal(common_grid_s(times, shared_clock=True), np.sort(np.concatenate(times)))
    grid = common_grid_s(times, shared_clock=False)
    np.testing.assert_allclose(grid, 0.02 * np.arange(4))
    assert math.isclose(grid[-1], 0.06) and grid[-1] <= 0.067
    assert common_grid_s([np.zeros(0), np.array([1.0])], shared_clock=False).tolist() == [1.0]


@pytest.mark.parametrize(
    ("text", "collision"),
    [
        ("SIM Hit ground at 2.4 m/s", True),
        ("SIM Hit ground at 0.3 m/s", False),
        ("SIM Hit ground at 0.479665 m/s", False),
        ("SIM Hit ground at 1.5 m/s", False),  # at the limit is not above it
        ("Crash: Disarming", True),
        ("Crash: collided with vehicle 3", True),
        ("crashed: no mode change", False),
        ("Disarming motors", False),
    ],
)
def test_collision_texts(text: str, collision: bool) -> None:
    assert is_collision(text, max_touchdown_speed_mps=1.5) is collision


def test_a_height_that_wanders_on_the_ground_before_the_takeoff_is_no_liftoff(tmp_path: Path) -> None:
    """A real EKF's altitude drifts by tenths of a metre while the vehicle waits on the ground:
    lift-off is judged from the take-off phase, against the height the vehicle had then."""

    def wander_then_climb(sysid: int, t_s: float) -> np.ndarray:
        ground = 0.4 * min(t_s / 4.0, 1.0)  # 0.4 m of estimate drift in the first 4 s, then still
        climb = max(t_s - 10.0, 0.0) * 1.0  # take-off at 10 s, 1 m/s
        offset = synthetic.OFFSETS.get(sysid, (0.0, 0.0, 0.0))
        return np.array([0.0, 0.0, ground + climb]) + np.asarray(offset)

    takeoff = [{"time_us": 10_000_000, "phase": "takeoff"}]
    run_dir = synthetic.write_run(tmp_path / "wander", wander_then_climb, phases=takeoff)
    values = json.loads(metrics_json(compute_metrics(load_run(run_dir, RunSpec()))))
    assert values["liftoff_s"] == pytest.approx(10.2, abs=0.03)
