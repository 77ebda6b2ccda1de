"""The mission's geofence in flight, over the real path: a vehicle that leaves it is landed.

A pair of quads whose follower flies 2 m east of its leader; the leader's path bends east to
x = 3 m, inside a fence whose east face is at x = 4 m, so the follower's slot leaves the fence.
``check`` holds the path's points and the starts inside the fence, not the slots around them, so the
mission flies; the follower's agent must end its flight the step it is outside, land it, and say
why, and the run must not say ok.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.results.telemetry import read_tlog
from gcs.run.supervisor import Supervisor

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

FENCE_X_MAX_M = 4.0
MISSION = {
    "swarm": "fence-pair",
    "vehicles": [
        {"system_id": 1, "name": "L", "role": "leader", "initial_position_m": [0, 0, 0]},
        {"system_id": 2, "name": "F", "initial_position_m": [2, 0, 0]},
    ],
    "formations": {"pair": {"kind": "custom", "offsets_m": {"L": [0, 0, 0], "F": [2, 0, 0]}}},
    "topology": {"kind": "complete"},
    "reference": {"waypoints_m": [[0, 2, 4], [3, 8, 4]], "climb_altitude_m": 4},
    "safety": {"geofence": {"min_m": [-4, -4, 0], "max_m": [FENCE_X_MAX_M, 12, 8]}},
    "timing": {"time_limit_s": 60},
    "outputs": {"plots": False},
}


def test_a_vehicle_outside_the_geofence_is_landed_and_named(tmp_path: Path) -> None:
    mission = tmp_path / "fence-pair.yaml"
    mission.write_text(yaml.safe_dump(MISSION))
    result = Supervisor(mission, tmp_path / "run").run()
    assert not result.ok
    follower = result.outcomes[2]
    assert follower.status == "failed", follower
    assert (
        "geofence: vehicle 2 (F) is" in follower.reason
        and "outside the geofence (x max 4 m)" in follower.reason
    )
    assert follower.landed, follower
    x = read_tlog(result.out_dir / "vehicle-2.tlog").pos_enu_m[:, 0]  # the SITL's frame is the mission's
    assert FENCE_X_MAX_M < np.nanmax(x) < FENCE_X_MAX_M + 0.5  # caught at the face, not flown on out
