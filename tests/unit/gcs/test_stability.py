"""The swarm's linearised closed loop (``gcs.core.stability``): its verdicts, the schedule, and `check`."""

from __future__ import annotations

import dataclasses
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.cli.main import main
from gcs.core import stability
from gcs.core.gains import ControlConfig, FormationGains, ObserverGains
from gcs.core.stability import MAX_RHO, closed_loop_matrix, spectral_radius, stable_relay_depth
from gcs.flight.plan import control_config
from protocols.formations import generate
from protocols.graph import complete_edges, nearest_k_edges, ring_edges
from protocols.mission import load_mission
from protocols.thrust_vector import ThrustLimits

CONFIG = ControlConfig(thrust=ThrustLimits(mass_kg=0.26, max_thrust_n=5.0, max_tilt_rad=0.5))
STIFF = dataclasses.replace(CONFIG, formation=FormationGains(lam=5.0, k=6.0))  # the S3 missions' gains


def _chain(count: int) -> list[tuple[int, int]]:
    return [(k, k + 1) for k in range(count - 1)]


def test_a_leader_alone_is_its_backstepping_loop() -> None:
    """One vehicle: the model's poles are those of Eq. 24's error dynamics with the attitude lag,
    all inside the unit circle; the matrix has five states."""
    a = closed_loop_matrix(1, [], [0], CONFIG, 0.02)
    assert a.shape == (5, 5)
    assert np.abs(np.linalg.eigvals(a)).max() < MAX_RHO


def test_the_ring_of_9_is_unstable_at_the_old_relay_depth_and_chains_and_complete_graphs_are_not() -> None:
    """Ring of 9 at depth 4: ρ = 1.0098 per 20 ms, period 1.7 s (the SITL flew ≈ 1.5 s)."""
    rho, period_s = spectral_radius(9, ring_edges(9), [0], CONFIG, 0.02)
    assert rho > 1.005
    assert 1.2 <= period_s <= 2.2
    assert spectral_radius(9, complete_edges(9), [0], CONFIG, 0.02)[0] < MAX_RHO
    assert spectral_radius(9, _chain(9), [0], CONFIG, 0.02)[0] < MAX_RHO


@pytest.mark.parametrize("count", range(3, 17))
def test_every_ring_chain_and_nearest_k_grid_of_3_to_16_is_scheduled_stable(count: int) -> None:
    grid = generate("grid", count, 2.0)
    graphs = [ring_edges(count), _chain(count), *(nearest_k_edges(grid, k) for k in (2, 3, 4))]
    for edges in graphs:
        for leader in (0, count // 2):
            _, rho = stable_relay_depth(count, edges, [leader], CONFIG, 0.02)
            assert rho < MAX_RHO


def test_the_schedule_keeps_the_deepest_relay_where_it_is_stable() -> None:
    """Chains and complete graphs keep depth 4 (their quicker convergence); rings of 8+ go lower."""
    assert stable_relay_depth(9, _chain(9), [0], CONFIG, 0.02)[0] == 4
    assert stable_relay_depth(9, complete_edges(9), [0], CONFIG, 0.02)[0] == 4
    assert stable_relay_depth(9, ring_edges(9), [0], CONFIG, 0.02)[0] < 4


def test_stiff_gains_on_a_ring_are_unstable_at_every_depth() -> None:
    depth, rho = stable_relay_depth(9, ring_edges(9), [0], STIFF, 0.02)
    assert rho >= MAX_RHO
    assert 1 <= depth <= 4


def _grid_ring(tmp_path: Path, gains: dict | None) -> Path:
    offsets = generate("grid", 9, 2.5, columns=3)
    document = {
        "swarm": "grid-ring",
        "vehicles": [
            {"system_id": i + 1, "name": f"V{i}", "initial_position_m": [float(x), float(y), 0.0]}
            | ({"role": "leader"} if i == 0 else {})
            for i, (x, y, _) in enumerate(offsets)
        ],
        "formations": {"grid": {"kind": "grid", "spacing_m": 2.5, "columns": 3}},
        "topology": {"kind": "ring"},
        "reference": {"waypoints_m": [[0, 15, 5], [15, 15, 5]], "climb_altitude_m": 5},
        "safety": {"min_separation_m": 1.0},
    }
    if gains is not None:
        document["gains"] = gains
    path = tmp_path / "grid-ring.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def test_check_accepts_a_ring_at_the_default_gains(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _grid_ring(tmp_path, None)
    assert main(["check", str(path)]) == 0
    assert capsys.readouterr().out.startswith(f"ok {path}")


def test_check_refuses_an_unstable_ring_naming_the_margin(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _grid_ring(tmp_path, {"formation": {"lambda_per_s": 5.0, "k_per_s": 6.0}})
    assert main(["check", str(path)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "Traceback" not in captured.err
    assert f"{path}: topology: ring" in captured.err
    assert "spectral radius 1.00" in captured.err and "growing x" in captured.err


def test_agents_asking_at_once_share_one_computation(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every agent asks for its graph's relay depth as its preflight ends, each with its own
    vehicle's thrust limits: 128 agent threads each computing the same eigenvalues kept a
    128-vehicle grid from finishing preflight in 94 s. What the linear model cannot tell apart
    (limits, the observer's time constant) is one question, answered once while the others wait."""
    computed = []
    compute = stability._relay_depth

    def counted(*key: object) -> tuple[int, float]:
        computed.append(key)
        return compute(*key)

    monkeypatch.setattr(stability, "_relay_depth", counted)
    edges = ring_edges(11)  # a graph no other test asks about, so nothing is cached yet
    configs = [
        dataclasses.replace(
            CONFIG,
            thrust=ThrustLimits(mass_kg=0.2 + 0.01 * k, max_thrust_n=4.0 + k, max_tilt_rad=0.3 + 0.01 * k),
            observer=ObserverGains(tau_s=0.2 + 0.05 * k),
        )
        for k in range(8)
    ]
    with ThreadPoolExecutor(len(configs)) as pool:
        answers = list(pool.map(lambda c: stable_relay_depth(11, edges, [3], c, 0.02), configs))
    assert len(computed) == 1
    assert answers == [compute(11, tuple(edges), (3,), CONFIG, 0.02)] * len(configs)


@pytest.mark.parametrize("tau_s", [0.0, 0.3])
def test_check_judges_the_observer_the_flight_flies(tmp_path: Path, tau_s: float) -> None:
    """``gains.disturbance_tau_s: 0`` turns the observer off in flight, which changes the loop (no
    drag model, the default lag): `check` judged every mission with the default observer."""
    gains = {"formation": {"lambda_per_s": 5.0, "k_per_s": 6.0}, "disturbance_tau_s": tau_s}
    mission = load_mission(_grid_ring(tmp_path, gains))
    count, edges, leaders = stability._mission_graph(mission)
    flown = control_config(mission, mass_kg=0.26, max_thrust_n=5.0)
    assert (flown.observer is None) == (tau_s == 0.0)
    _, rho = stable_relay_depth(count, edges, leaders, flown, mission.timing.control_period_us * 1e-6)
    (problem,) = stability.stability_problems(mission)
    assert f"spectral radius {rho:.4f} " in problem
