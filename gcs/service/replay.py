"""A finished run replayed from its directory: the vehicles' tlogs read back (the same reading the
metrics use, :mod:`gcs.results.telemetry` and :mod:`gcs.results.placement`: the run's clock and
the mission frame), resampled on one time axis for the view, with the epochs, phases and verdict.

The view plays it on the page (one document, then no server work per frame). Samples are the
logged positions interpolated at ``rate_hz`` (10 Hz by default: a 128-vehicle, 100 s run is about
5 MB of JSON), heading and armed bit and mode held from the last sample; formation errors as the
live view computes them (:mod:`gcs.service.formation_error`), against the epoch in force.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gcs.results.logs import sysid_of_tlog
from gcs.results.placement import placed
from gcs.results.report import EPOCHS_FILENAME
from gcs.results.run_info import read_outcomes, read_run_info
from gcs.results.telemetry import VehicleTelemetry, read_tlog
from gcs.service.formation_error import formation_errors
from gcs.service.link_watch import mode_name
from gcs.service.scene import mission_scene
from gcs.service.timeline_view import parse_timeline
from protocols.errors import UserError
from protocols.mission import load_mission


def _held(t_s: np.ndarray, values: np.ndarray, grid_s: np.ndarray) -> np.ndarray:
    """The last value at or before each grid time (the first one before any)."""
    index = np.clip(np.searchsorted(t_s, grid_s, side="right") - 1, 0, len(t_s) - 1)
    return values[index]


def replay_document(run_dir: Path, rate_hz: float = 10.0) -> dict:
    """The replay of a run directory (module docstring).

    Raises:
        UserError: the directory has no mission copy or no vehicle log, or a log cannot be read.
    """
    mission_path = run_dir / "mission.yaml"
    if not mission_path.is_file():
        raise UserError(f"{run_dir}: no mission.yaml, so this is no run directory.")
    mission = load_mission(mission_path)
    scene = mission_scene(mission, f"{run_dir.name}/mission.yaml")
    info = read_run_info(run_dir)
    logs: dict[int, VehicleTelemetry] = {}
    for path in sorted(run_dir.glob("vehicle-*.tlog")):
        sysid = sysid_of_tlog(path)
        telemetry, _ = placed(read_tlog(path, sysid), info, path)
        if telemetry.t_s.size:
            logs[telemetry.sysid] = telemetry
    if not logs:
        raise UserError(f"{run_dir}: no vehicle log with positions in it to replay.")
    epochs_file = run_dir / EPOCHS_FILENAME
    timeline = parse_timeline(epochs_file.read_text() if epochs_file.is_file() else "")
    first_s = min(float(t.t_s[0]) for t in logs.values())
    last_s = max(float(t.t_s[-1]) for t in logs.values())
    grid_s = np.arange(first_s, last_s + 1e-9, 1.0 / rate_hz)
    start_us = timeline.start_us()
    zero_s = start_us / 1e6 if start_us is not None else first_s
    positions = {
        sysid: np.stack([np.interp(grid_s, t.t_s, t.pos_enu_m[:, k]) for k in range(3)], axis=1)
        for sysid, t in logs.items()
    }
    errors = {sysid: np.full(grid_s.size, np.nan) for sysid in logs}
    epoch_index = np.zeros(grid_s.size, dtype=int)
    for number, record in enumerate(timeline.epochs):
        after = grid_s * 1e6 >= record["time_us"] if number else np.ones(grid_s.size, dtype=bool)
        epoch_index[after] = number
    for number, record in enumerate(timeline.epochs):
        rows = epoch_index == number
        for sysid, error in formation_errors({s: p[rows] for s, p in positions.items()}, record).items():
            errors[sysid][rows] = error
    vehicles = {}
    for sysid, t in logs.items():
        yaw = _held(t.att_t_s, t.euler_rad[:, 2], grid_s) if t.att_t_s.size else np.zeros(grid_s.size)
        armed = _held(t.status_t_s, t.armed, grid_s) if t.status_t_s.size else np.zeros(grid_s.size, bool)
        mode = _held(t.status_t_s, t.mode, grid_s) if t.status_t_s.size else np.zeros(grid_s.size, int)
        vehicles[str(sysid)] = {
            "pos_m": np.round(positions[sysid], 3).tolist(),
            "yaw_rad": np.round(yaw, 3).tolist(),
            "armed": armed.astype(bool).tolist(),
            "mode": [mode_name(int(m)) for m in mode],
            "error_m": [None if np.isnan(e) else round(float(e), 4) for e in errors[sysid]],
        }
    events = [
        {
            "kind": "switch",
            "t_s": round(r["time_us"] / 1e6 - zero_s, 3),
            "sysid": None,
            "text": f"switch to {r['formation']} (epoch {r['epoch']}): {r.get('cause', '')}",
        }
        for r in timeline.epochs
        if r["epoch"] > 0
    ] + [
        {
            "kind": "hold" if name == "hold" else "phase",
            "t_s": round(t_us / 1e6 - zero_s, 3),
            "sysid": None,
            "text": name,
        }
        for name, t_us in timeline.phases
    ]
    outcomes = read_outcomes(run_dir) or {}
    for sysid, outcome in sorted(outcomes.items()):
        if outcome.status != "landed":
            events.append({"kind": "failure", "t_s": None, "sysid": sysid, "text": outcome.reason})
    metrics_file = run_dir / "metrics.json"
    return {
        "type": "replay",
        "run": run_dir.name,
        "scene": scene,
        "t_s": np.round(grid_s - zero_s, 3).tolist(),
        "epochs": [
            {**{k: r[k] for k in r if k != "offsets_track"}, "t_s": round(r["time_us"] / 1e6 - zero_s, 3)}
            for r in timeline.epochs
        ],
        "phases": [[name, round(t_us / 1e6 - zero_s, 3)] for name, t_us in timeline.phases],
        "vehicles": vehicles,
        "events": sorted(events, key=lambda e: (e["t_s"] is None, e["t_s"] or 0.0)),
        "outcomes": {str(s): o.status for s, o in outcomes.items()},
        "metrics": json.loads(metrics_file.read_text()) if metrics_file.is_file() else None,
    }
