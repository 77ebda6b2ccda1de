"""How far flown obstacle plans are from what they command: the planner's allowances (run by hand).

For each run directory (``swarm-gcs run MISSION --out DIR`` of a mission with obstacles), the plan
is recomputed from the run's ``mission.yaml`` (it must be the plan that flew: the switch steps are
compared with ``epochs.jsonl``) and every vehicle's commanded position at each control step
(``PhaseSchedule.planned_m``, the plan's execution model) is set against its logged position.
Printed, from the end of the climb to the landing:

- the loss of pair distance (commanded minus flown) of pairs whose commanded relative position
  moves (transitions, files at corners, splits, merges) and of rigid pairs, for pairs commanded
  within 1 m of the minimum separation, which ``SEPARATION_ALLOWANCE_M`` must cover;
- the loss of clearance of vehicles commanded within 0.75 m of the planned clearance, which
  ``TRACKING_ALLOWANCE_M`` must cover;
- the plan's, the commanded and the flown least separation and clearance.

    python benchmarks/planner_tracking.py RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from gcs.core.obstacle_field import ObstacleField
from gcs.core.planner_mission import planner_config_from_mission
from gcs.flight.switching import PhaseSchedule, mission_plan
from gcs.results.report import load_run
from protocols.mission import load_mission


def report(run_dir: Path) -> str:
    mission = load_mission(run_dir / "mission.yaml")
    config = planner_config_from_mission(mission)
    plan = mission_plan(mission)
    records = [json.loads(line) for line in (run_dir / "epochs.jsonl").read_text().splitlines()]
    schedule = PhaseSchedule.build(mission, plan, records[0]["time_us"])
    if [r["time_us"] for r in records if "epoch" in r] != list(schedule.switch_t_us):
        return f"{run_dir}: the plan recomputed now is not the one that flew; skipped"
    track = load_run(run_dir).track()
    t_s = (schedule.flight.start_t_us + schedule.period_us * np.arange(len(schedule.arc_m))) / 1e6
    cruise = (t_s >= schedule.path_start_t_us / 1e6) & (t_s <= schedule.flight.land_t_us / 1e6)
    rows = [track.row(sysid) for sysid in plan.sysids]
    flown = np.stack(
        [np.stack([np.interp(t_s, track.t_s, track.pos_enu_m[r, :, k]) for k in (0, 1)], -1) for r in rows], 1
    )[cruise]
    commanded = schedule.planned_m[cruise]
    i, j = np.triu_indices(len(rows), k=1)
    relative = commanded[:, i] - commanded[:, j]
    planned_d = np.linalg.norm(relative, axis=-1)
    flown_d = np.linalg.norm(flown[:, i] - flown[:, j], axis=-1)
    moving = np.linalg.norm(np.gradient(relative, axis=0), axis=-1) > 1e-6
    near = planned_d < config.min_separation_m + 1.0
    field = ObstacleField.from_obstacles(mission.obstacles)
    planned_c = field.point_clearance(commanded.reshape(-1, 2)).reshape(commanded.shape[:2])
    flown_c = field.point_clearance(flown.reshape(-1, 2)).reshape(flown.shape[:2])
    close = planned_c < config.clearance_m + 0.75

    def largest(values: np.ndarray) -> str:
        return f"{np.max(values):.2f} m" if values.size else "-"

    return "\n".join(
        [
            f"{run_dir}:",
            f"  separation: plan {plan.min_separation_m:.2f} m, commanded {planned_d.min():.2f} m, "
            f"flown {flown_d.min():.2f} m (minimum {config.min_separation_m:g} m)",
            f"  clearance: plan {plan.min_clearance_m:.2f} m, commanded {planned_c.min():.2f} m, "
            f"flown {flown_c.min():.2f} m (margin {mission.safety.obstacle_margin_m:g} m)",
            f"  pair distance lost within 1 m of the minimum: moving pairs "
            f"{largest((planned_d - flown_d)[near & moving])}, rigid pairs "
            f"{largest((planned_d - flown_d)[near & ~moving])}",
            f"  clearance lost within 0.75 m of the planned clearance: "
            f"{largest((planned_c - flown_c)[close])}",
        ]
    )


if __name__ == "__main__":
    for argument in sys.argv[1:]:
        print(report(Path(argument)))
