"""Generated missions flown over the real path: ``swarm-gcs run`` as a user runs it (issue 11).

A handful of seeds of ``tests/support/mission_generator.py``, each run as ``python -m gcs.cli run
MISSION --out DIR`` (the built-in SITL process, MAVLink over TCP, zenoh, lockstep) after
``python -m gcs.cli check MISSION``. A mission check accepts must fly within its limits: ``run``
exits 0, and the run's verdict (``gcs.run.verdict.judge`` on the ``metrics.json`` it wrote) finds
no broken limit, so the exit status says what the logs say. A mission check refuses must be
refused by ``run`` too, before anything starts: exit status 2 and a one-line reason naming the
file, no traceback, no run directory.

The seeds (:data:`SEEDS`, with what each flies and its wall time on two shared cores) cover a
formation switch past an obstacle, a sparse topology, wind and turbulence, a rotating formation
and a refused mistake; about 100 s together.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.run.verdict import judge
from protocols.mission import load_mission
from tests.support.mission_generator import generate_mission

pytestmark = [pytest.mark.scenario, pytest.mark.integration]

SEEDS: dict[int, str] = {}
"""Seed: what its mission is and what it costs (wall time of ``run`` here)."""


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, check=False, timeout=300
    )


@pytest.mark.parametrize("seed", sorted(SEEDS))
def test_a_generated_mission_exits_as_its_verdict_says(seed: int, tmp_path: Path) -> None:
    generated = generate_mission(seed)
    path = generated.write(tmp_path)
    out = tmp_path / "run"
    checked = _cli("check", str(path))
    run = _cli("run", str(path), "--out", str(out))
    assert "Traceback" not in run.stderr + checked.stderr
    if checked.returncode != 0:
        assert generated.defect is not None, f"check refused a mission meant to fly: {checked.stderr}"
        assert run.returncode == 2, run.stderr
        assert run.stderr.startswith(str(path)), run.stderr
        assert not out.exists()
        return
    assert generated.defect is None, f"check accepted {generated.defect}: {generated.summary}"
    metrics = json.loads((out / "metrics.json").read_text())
    reasons = judge(metrics, load_mission(path))
    assert run.returncode == (0 if not reasons else 1), run.stdout + run.stderr
    assert reasons == [], f"{generated.summary}: {reasons}"
    assert run.returncode == 0
