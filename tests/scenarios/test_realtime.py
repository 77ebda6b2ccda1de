"""Scenario 1 on the real-time clock, the way the GCS flies real autopilots: paced by the wall clock.

Nothing waits for anyone here: the simulator steps at twice real time whether or not the agents
have answered, and each agent uses its neighbours' latest states with their age checked. So the
run does not replay exactly; it is judged by bounds with room for a loaded machine's jitter
(lockstep's S1 test holds the tight ones).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.scenarios.conftest import Flight, edited_mission

pytestmark = [pytest.mark.scenario, pytest.mark.integration]


def _realtime(document: dict) -> None:
    document["timing"]["clock"] = "realtime"
    document["timing"]["speed_up"] = 2.0
    # The default 0.4 s of swarm clock is 0.2 s of wall time at twice real time: twice as strict as a
    # real flight's (a 0.2 s stall of a loaded CI host lost a healthy vehicle). 0.8 s keeps the
    # real-time default's 0.4 s of wall time.
    document["safety"]["vehicle_loss_s"] = 0.8
    document["outputs"]["plots"] = False


def test_s1_on_the_realtime_clock_forms_and_reaches_the_goal(fly: Flight, tmp_path: Path) -> None:
    result = fly(edited_mission("paper-s1-diamond", tmp_path / "s1-realtime.yaml", _realtime))
    assert result.ok, result.reasons
    assert {o.status for o in result.outcomes.values()} == {"landed"}
    metrics = result.metrics
    assert metrics["formation"]["converged"]
    assert metrics["formation"]["convergence_after_liftoff_s"] <= 5.0
    assert metrics["formation"]["steady_state_rms_m"] <= 0.05
    assert metrics["collisions"]["count"] == 0
    assert metrics["goal"]["error_m"] <= 0.2
    # Paced by the wall clock: the flight cannot have run much faster than the asked speed-up.
    assert result.sim_s / result.wall_s <= 2.5
