"""sitl/core stays a pure numerical core: no I/O, clocks or global randomness, and a fixed seed replays."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np

from protocols.world import Gust, Turbulence, Wind, World
from sitl.core import SimParams
from tests.unit.sitl.conftest import fly, make_fleet, offboard

CORE = Path(__file__).resolve().parents[3] / "sitl" / "core"
ALLOWED_ROOTS = {
    "__future__",
    "collections",
    "dataclasses",
    "enum",
    "math",
    "typing",
    "numba",
    "numpy",
    "scipy",
    "pydantic",
}
ALLOWED_PACKAGES = ("protocols.", "sitl.core")
FORBIDDEN_CALLS = {"time", "perf_counter", "monotonic", "default_rng", "seed"}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_core_modules_import_only_the_numerical_stack_and_protocols() -> None:
    modules = sorted(CORE.glob("*.py"))
    assert len(modules) >= 8
    for path in modules:
        for name in _imports(path):
            assert name.split(".")[0] in ALLOWED_ROOTS or name.startswith(ALLOWED_PACKAGES), (
                f"{path.name}: {name}"
            )
        calls = {
            node.func.attr
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
        }
        assert not calls & FORBIDDEN_CALLS, (
            f"{path.name} reads a clock or seeds randomness: {calls & FORBIDDEN_CALLS}"
        )


TRANSPORTS = ("zenoh", "pymavlink", "sitl.endpoint", "sitl.clock", "sitl.transport")


def test_importing_the_core_pulls_in_no_transport() -> None:
    code = (
        "import sys, sitl.core, protocols.geometry, protocols.world;"
        f"print([m for m in {TRANSPORTS!r} if m in sys.modules])"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


NOISE = SimParams(noise={"pos_m": 0.05, "vel_mps": 0.02, "euler_rad": 0.001, "rate_rad_s": 0.01})
GUSTY = World(
    wind=Wind(
        gusts=[Gust(start_s=0.5, end_s=1.5, peak_mps=(1.0, 1.0, 1.0))],
        turbulence=Turbulence(intensity_mps=(0.5, 0.5, 0.2)),
    )
)
START = [(0.0, 0.0, 3.0), (3.0, 0.0, 3.0), (6.0, 0.0, 3.0)]


def _noisy_gusty_flight(seed: int):
    fleet = make_fleet(count=3, params=NOISE, world=GUSTY, positions=START, seed=seed)
    offboard(fleet)
    fly(fleet, 2.0, lambda f: (np.array([0.05, 0.0, 0.0]), 0.34))
    return fleet.telemetry()


def test_the_same_seed_replays_a_noisy_gusty_flight_exactly() -> None:
    first, second, other = _noisy_gusty_flight(42), _noisy_gusty_flight(42), _noisy_gusty_flight(43)
    np.testing.assert_array_equal(first.pos_enu_m, second.pos_enu_m)
    np.testing.assert_array_equal(first.wind_enu_mps, second.wind_enu_mps)
    assert not np.array_equal(first.pos_enu_m, other.pos_enu_m)


def test_sensor_noise_has_the_configured_spread_and_the_truth_is_untouched() -> None:
    fleet = make_fleet(count=400, params=SimParams(noise={"pos_m": 0.1}), positions=[(0.0, 0.0, 0.0)] * 400)
    samples = fleet.telemetry().pos_enu_m
    assert abs(samples.std() - 0.1) < 0.01
    np.testing.assert_array_equal(fleet.true_state()[6], 0.0)
    np.testing.assert_array_equal(fleet.telemetry().vel_enu_mps, 0.0)  # no velocity noise configured
