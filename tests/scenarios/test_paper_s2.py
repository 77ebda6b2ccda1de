"""Paper scenario 2: S1 with a 20–25 s gust on x, y, z within ±1 m/s, and a per-vehicle turbulence variant."""

from __future__ import annotations

import pytest

from tests.scenarios.conftest import Flight

pytestmark = [pytest.mark.scenario, pytest.mark.integration]


def test_s2_gust_keeps_the_formation_together(fly: Flight) -> None:
    run = fly("paper-s2-wind")
    assert run.ok, run.reasons
    (gust,) = run.metrics["disturbances"]
    assert (gust["start_s"], gust["end_s"]) == (20.0, 25.0)
    assert gust["peak_m"] <= 0.05
    assert gust["recovery_time_s"] is not None and gust["recovery_time_s"] <= 1.0
    assert run.metrics["collisions"]["count"] == 0
    print(f"S2 gust: peak formation error {gust['peak_m']} m, leader path deviation "
          f"{gust.get('leader_path_deviation_m')} m")  # fmt: skip


def test_s2_turbulence_is_flown_and_reported(fly: Flight) -> None:
    run = fly("paper-s2-turbulence")
    assert run.ok, run.reasons
    (gust,) = run.metrics["disturbances"]
    assert gust["peak_m"] is not None
    assert run.metrics["formation"]["converged"]
    print(f"S2 turbulence: peak formation error {gust['peak_m']} m, "
          f"steady-state RMS {run.metrics['formation']['steady_state_rms_m']} m")  # fmt: skip
