"""Generated missions flown over the real path: ``swarm-gcs run`` as a user runs it (issue 11).

A handful of seeds of ``tests/support/mission_generator.py``, each checked by ``swarm-gcs check``
(run in this process) and run as ``python -m gcs.cli run MISSION --out DIR`` (the built-in SITL
process, MAVLink over TCP, zenoh, lockstep). A mission check accepts must fly within its limits:
``run`` exits 0, and the run's verdict (``gcs.run.verdict.judge`` on the ``metrics.json`` it
wrote) finds no broken limit, so the exit status says what the logs say. A mission check refuses
must be refused by ``run`` too, before anything starts: exit status 2, every reason a line naming
the file, no traceback, no run directory.

The seeds (:data:`SEEDS`, with what each flies and the wall time of its test measured at a load
average of 5 on two shared cores) cover formation switches past obstacles on sparse graphs, a
rotating formation, crosswind, parked starts and a refused mistake: 124-126 s together in two
runs (a fifth, seed 34, a line of 3 past a polygon, took 48 s and was left out for the 150 s
budget).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.run.verdict import judge
from protocols.mission import load_mission
from tests.support.inprocess_flight import check_mission
from tests.support.mission_generator import generate_mission

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

SEEDS = {
    13: "15 custom, star, turbulence, two followers on each other's slot: refused (take-off), 5-9 s",
    49: "3 in a V, star, three legs with turns and climbs, crosswind, parked: 49 s flown, 28-43 s",
    147: "3 custom rotating with the path, nearest-2, L-wall, crosswind: custom-line-custom, 30-52 s",
    277: "4 in a grid on a chain, polygon, crosswind: grid -> line -> grid, 62 s flown, 37-42 s",
}
"""Seed: what its mission is and what it costs."""


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, check=False, timeout=300
    )


@pytest.mark.parametrize("seed", sorted(SEEDS))
def test_a_generated_mission_exits_as_its_verdict_says(seed: int, tmp_path: Path) -> None:
    generated = generate_mission(seed)
    path = generated.write(tmp_path)
    out = tmp_path / "run"
    checked = check_mission(path)  # swarm-gcs check itself, in this process
    run = _cli("run", str(path), "--out", str(out))
    assert "Traceback" not in run.stderr
    if checked.refusal is not None:
        assert generated.defect is not None, f"check refused a mission meant to fly: {checked.refusal}"
        assert run.returncode == 2, run.stderr
        assert all(str(path) in line for line in run.stderr.strip().splitlines()), run.stderr
        assert not out.exists()
        return
    assert generated.defect is None, f"check accepted {generated.defect}: {generated.summary}"
    metrics = json.loads((out / "metrics.json").read_text())
    reasons = judge(metrics, load_mission(path))
    assert run.returncode == (0 if not reasons else 1), run.stdout + run.stderr
    assert reasons == [], f"{generated.summary}: {reasons}"
    assert run.returncode == 0
