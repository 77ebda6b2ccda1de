"""The run's verdict: did the flight keep the mission's own limits, judged from its logged telemetry.

:func:`judge` reads only ``metrics.json`` (computed from the tlogs by :mod:`gcs.results.report`) and
the mission, so the verdict is what the logs show rather than what a controller believed. A run
passes when every limit held; otherwise each broken limit is one sentence naming the vehicle (or
pair) and the time (seconds of the run's clock, as in ``metrics.json``):

- clearance: no vehicle centre nearer an obstacle than ``safety.obstacle_margin_m``;
- separation: no two vehicles nearer than ``safety.min_separation_m``;
- collisions: none reported by the vehicles;
- goal: the leader ends within ``reference.acceptance_radius_m`` of it;
- formation: every epoch the mission flies converged (largest follower error below the metrics'
  threshold, held for their hold time) or, where it never did (strong turbulence), stayed within
  ``safety.max_formation_error_m`` over its second half (the steady figures), except the
  intermediate stages of a staged transition and epochs replaced less than the metrics' hold time
  (2 s) after their transition is over (``settled_s``: the obstacle plan's transitions are clocked
  by the leader's travel and last longer where it slows; else the planner's 5 s): a merge one
  control step before the switch back, or a formation held for one transition, cannot show
  convergence; they are steps of a change, judged by separation and clearance alone; and once
  converged, no follower strayed farther than ``safety.max_formation_error_m`` from its slot
  (default half the default minimum separation: two neighbours each that far off their slots,
  towards each other, would use up 1 m; the paper's missions stay below 0.1 m once formed).

Pure: no files, no clocks. The supervisor's ``_judge`` calls it after ``process_run``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from gcs.core.metrics import CONVERGENCE_HOLD_S, transition_end_s
from protocols.mission import Mission

_STAGE = " stage "  # the planner's name of an intermediate stage ("line stage 1/2")


def judge(metrics: Mapping[str, object], mission: Mission) -> list[str]:
    """Every limit of ``mission`` that the flight in ``metrics`` (``metrics.json`` as loaded) broke.

    Returns:
        One sentence per broken limit, naming the vehicle(s) and the time; empty when the flight
        kept every limit.
    """
    names = {v.system_id: v.name for v in mission.vehicles}
    return [
        *_collisions(metrics, names),
        *_clearance(metrics, mission, names),
        *_separation(metrics, mission, names),
        *_goal(metrics, mission, names),
        *_formation(metrics, names, mission.safety.max_formation_error_m),
    ]


def _name(names: Mapping[int, str], sysid: object) -> str:
    return f"{names.get(int(sysid), '?')} (system id {sysid})" if sysid is not None else "an unknown vehicle"


def _collisions(metrics: Mapping, names: Mapping[int, str]) -> list[str]:
    collisions = metrics.get("collisions") or {}
    return [
        f"collision: {_name(names, e['sysid'])} reported {e['text']!r} at t={e['t_s']:.2f} s"
        for e in collisions.get("events", ())
    ]


def _clearance(metrics: Mapping, mission: Mission, names: Mapping[int, str]) -> list[str]:
    obstacles = metrics.get("obstacles")
    margin = mission.safety.obstacle_margin_m
    if obstacles is None:
        return []
    kinds = [o.kind for o in (*mission.obstacles, *mission.unmapped_obstacles)]

    def what(index: int) -> str:
        kind = kinds[index] if 0 <= index < len(kinds) else "unknown"
        mapped = "unmapped obstacle" if index >= len(mission.obstacles) else "obstacle"
        return f"{mapped} {index} ({kind})"

    breaches: Sequence[Mapping] = obstacles.get("below_margin") or ()
    if (
        not breaches
        and obstacles.get("min_clearance_m") is not None
        and obstacles["min_clearance_m"] < margin
    ):
        t_s = obstacles["t_s"]
        breaches = [{**obstacles, "from_s": t_s, "to_s": t_s, "min_m": obstacles["min_clearance_m"]}]
    return [
        f"clearance: {_name(names, b['sysid'])} came {b['min_m']:.2f} m from {what(int(b['obstacle']))} "
        f"at t={b['t_s']:.2f} s (below the obstacle margin {margin:g} m from {b['from_s']:.2f} to "
        f"{b['to_s']:.2f} s)"
        for b in breaches
    ]


def _separation(metrics: Mapping, mission: Mission, names: Mapping[int, str]) -> list[str]:
    separation = metrics.get("separation") or {}
    minimum = mission.safety.min_separation_m
    breaches: Sequence[Mapping] = separation.get("below_minimum") or ()
    if not breaches and separation.get("min_m") is not None and separation["min_m"] < minimum:
        t_s = separation["t_s"]
        breaches = [{**separation, "from_s": t_s, "to_s": t_s}]
    return [
        f"separation: {_name(names, b['pair'][0])} and {_name(names, b['pair'][1])} came "
        f"{b['min_m']:.2f} m apart at t={b['t_s']:.2f} s (below min_separation_m {minimum:g} m from "
        f"{b['from_s']:.2f} to {b['to_s']:.2f} s)"
        for b in breaches
    ]


def _goal(metrics: Mapping, mission: Mission, names: Mapping[int, str]) -> list[str]:
    goal = metrics.get("goal")
    radius = mission.reference.acceptance_radius_m
    if goal is None:
        return []
    error = goal.get("error_m")
    if error is not None and error <= radius:
        return []
    ended = "has no position" if error is None else f"ended {error:.2f} m from it"
    return [
        f"goal: the leader {_name(names, goal.get('leader'))} {ended} at t={goal.get('at_s', 0.0):.2f} s "
        f"(goal {tuple(goal.get('target_enu_m', ()))}, acceptance_radius_m {radius:g} m)"
    ]


def _formation(metrics: Mapping, names: Mapping[int, str], bound_m: float) -> list[str]:
    formation = metrics.get("formation") or {}
    threshold = formation.get("threshold_m", 0.1)
    reasons = []
    epochs = [e for e in metrics.get("epochs") or () if e["end_s"] > e["start_s"]]
    for k, e in enumerate(epochs):
        label = f"epoch {e['epoch']} ({e['formation']}, {e['start_s']:.2f} to {e['end_s']:.2f} s)"
        formed_s = e["end_s"] - transition_end_s(e["start_s"], e.get("settled_s"))
        brief = k + 1 < len(epochs) and formed_s < CONVERGENCE_HOLD_S
        followers = sum(len(members) - 1 for members in (e.get("teams") or {}).values())
        if _STAGE in e["formation"] or brief or (e.get("teams") is not None and followers == 0):
            continue  # a step of a change, or teams of one vehicle each: no formation to hold
        if e.get("converged_at_s") is None:
            worst = e.get("steady_peak_m")
            if worst is not None and worst <= bound_m:
                continue  # held within the mission's bound (turbulence), if never within the threshold
            how = (
                ""
                if worst is None
                else f"; in its second half {_name(names, e.get('steady_peak_sysid'))} was {worst:.2f} m "
                f"from its slot at t={e.get('steady_peak_t_s', 0.0):.2f} s, beyond "
                f"safety.max_formation_error_m {bound_m:g} m"
            )
            reasons.append(f"formation: {label} never converged to within {threshold:g} m{how}")
        elif e.get("steady_peak_m") is not None and e["steady_peak_m"] > bound_m:
            reasons.append(
                f"formation: in {label}, once formed, {_name(names, e.get('steady_peak_sysid'))} was "
                f"{e['steady_peak_m']:.2f} m from its slot at t={e.get('steady_peak_t_s', 0.0):.2f} s, "
                f"beyond safety.max_formation_error_m {bound_m:g} m"
            )
    return reasons
