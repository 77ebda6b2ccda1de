"""A 3x3 grid on a ring through 90° corners in a 3 m/s crosswind, over the real path (issue 11, classes 4, 9).

Before: the ring grew a ±0.4–0.7 m oscillation from the last corner on that never decayed (run
FAILED, 0.59 m from a slot at rest), and the crosswind left the leader 0.2 m downwind. Measured
now: ok, peak formation error 0.058 m, steady RMS 0.016 m, the leader 5 mm from its goal at rest.
About 30 s of wall time.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.scenarios.conftest import Flight

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

MISSION = Path(__file__).parent / "missions" / "grid-ring-crosswind.yaml"


def test_grid_on_a_ring_flies_corners_in_a_crosswind_without_oscillation_or_offset(fly: Flight) -> None:
    result = fly(MISSION)
    assert result.ok, result.reasons
    formation = result.metrics["formation"]
    assert formation["converged"]
    assert formation["peak_m"] <= 0.3
    assert formation["steady_state_rms_m"] <= 0.05
    assert result.metrics["goal"]["error_m"] <= 0.05  # at rest in the wind: the leader's steady offset
