"""Algorithm 1 of the paper: the leader's path, the followers' clearance, and topology switching.

``plan_mission`` turns a mission's geometry into a :class:`~gcs.core.plan.Plan`:

1. The swarm leader's path is the straight line to the goal if it keeps the clearance (safety
   margin + vehicle radius) from every obstacle, else the shortest path around the inflated
   obstacles (:func:`gcs.core.visibility.shortest_path`), with its corners rounded
   (:func:`gcs.core.visibility.smooth_corners`).
2. The nominal formation is rolled out along it (:mod:`gcs.core.plan_check`). At the first place
   where a vehicle would come too close to an obstacle, the candidate topologies are built: a
   single file behind the leader, and a split into two files of which the second becomes a team
   with its own leader and its own path on the obstacle's other side. Each switches when the
   leader first has the obstacle within the detection range, moves to its slots in staged
   straight-line transitions that keep the minimum separation (slots assigned by
   ``linear_sum_assignment`` on squared distances, so moves do not cross), and returns to the
   nominal formation (re-merging the teams first) at the first point where the nominal
   formation is clear up to the look-ahead past the return and the whole return is safe.
3. Every candidate is checked by rolling the whole plan out; among the safe ones the planner
   takes the one of least cost over a common stretch: the total distance flown by all vehicles
   (``cost="path_length"``, the default) or Σ ∫‖v‖² dt (``"energy"``), a split having to be
   cheaper than the single file by ``split_margin``. Then it moves on to the next place where
   the plan is not clear.

Every topology is checked for the path-to-a-leader condition before it is used. When nothing
works the result says why, in a sentence starting "no feasible path: ", and no exception escapes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from functools import partial
from itertools import pairwise
from typing import Any

import numpy as np

from gcs.core.obstacle_field import ObstacleField
from gcs.core.plan import Plan, PlanResult
from gcs.core.plan_building import (
    PLANNING_ALLOWANCE_M,
    InfeasibleError,
    PlanningContext,
    blocked_end,
    describe_violation,
    grid,
    nominal_phase,
    offsets_in_path_frame,
    plan_of,
)
from gcs.core.plan_check import RolloutCheck, Violation, check_positions
from gcs.core.plan_rollouts import (
    adopt_check,
    check_committed,
    first_committed_violation,
    grid_slice,
    rollout_window,
)
from gcs.core.planner_config import PlannerConfig, validate_config
from gcs.core.polyline import Polyline
from gcs.core.switch_candidates import SPLIT_MODES, Candidate, line_candidate, split_candidate
from gcs.core.visibility import shortest_path, smooth_corners
from protocols.geometry import lengths

__all__ = ["PlannerConfig", "plan_mission"]


def plan_mission(config: PlannerConfig, obstacles: Sequence[Any]) -> PlanResult:
    """Plan the swarm's way to the goal past ``obstacles`` (``protocols.world`` models).

    Args:
        config: the mission's geometry and limits.
        obstacles: circles, segments and polygons of the mission's world.

    Returns:
        A feasible plan, or the reason there is none (``problem`` starts "no feasible path: ").

    Raises:
        UserError: when ``config`` itself is inconsistent (naming the field).
    """
    validate_config(config)
    try:
        return PlanResult(plan=_plan(config, ObstacleField.from_obstacles(obstacles)))
    except InfeasibleError as reason:
        return PlanResult(plan=None, problem=f"no feasible path: {reason}")


def _plan(config: PlannerConfig, full_field: ObstacleField) -> Plan:
    clearance = config.stop_clearance_m
    stops = [np.asarray(p, dtype=float) for p in (config.start_enu_m, *config.via_enu_m, config.goal_enu_m)]
    labels = ["start", *(f"waypoint {k + 1}" for k in range(len(config.via_enu_m))), "goal"]
    for label, point in zip(labels, stops, strict=True):
        value, source = full_field.point_clearance_and_source(point[None])
        if value[0] < clearance:
            raise InfeasibleError(
                f"the leader's {label} ({point[0]:g}, {point[1]:g}) is {value[0]:.2f} m from "
                f"{full_field.descriptions[source[0]]}, less than the clearance {clearance:g} m"
            )
    planning = config.clearance_m + PLANNING_ALLOWANCE_M
    legs = []
    leg_lengths: list[float] = []
    for a, b in pairwise(stops):
        leg = shortest_path(a, b, full_field, planning, config.path_tolerance_m)
        if leg is None:
            raise InfeasibleError(
                f"no collision-free path for the leader from ({a[0]:g}, {a[1]:g}) to "
                f"({b[0]:g}, {b[1]:g}) keeping {clearance:g} m from every obstacle"
            )
        leg_lengths.append(float(np.sum(lengths(np.diff(leg, axis=0)))))
        legs.append(leg if not legs else leg[1:])
    raw = np.vstack(legs)
    path, altitudes = _with_altitudes(
        config, leg_lengths, Polyline.through(smooth_corners(raw, full_field, planning, config.turn_radius_m))
    )
    count = len(config.sysids)
    reach = (count + 1) * config.spacing_m + float(np.max(np.linalg.norm(config.nominal_offsets_m, axis=1)))
    field = full_field.near_polyline(path.points_m, reach + config.clearance_m)
    hover_m = config.transition_m * (2 * count + 2)
    s_grid = grid(0.0, path.length_m + hover_m, config.sample_step_m)
    nominal = nominal_phase(config, path, 0.0, np.arange(count), "start of the mission")
    ctx = PlanningContext(
        config=config,
        field=field,
        path=path,
        s_grid=s_grid,
        nominal_phase=nominal,
        nominal_clear=np.zeros(len(s_grid), dtype=bool),
        descriptions=full_field.descriptions,
        phases=[nominal],
        altitudes_m=altitudes,
    )
    ctx.nominal_clear = _safe_samples(ctx, check_committed(ctx))
    cursor = 0.0
    resolved: list[tuple[int, Violation, float]] = []  # (phases before, violation, cursor) per stretch
    while True:
        violation = first_committed_violation(ctx, cursor)
        if violation is None:
            return _finish(ctx, check_committed(ctx))
        try:
            start = (len(ctx.phases), violation, cursor)
            chosen = _resolve(ctx, violation, cursor)
        except InfeasibleError as later:
            start, chosen = _backtrack(ctx, resolved, blocked_end(ctx, violation.s_m), later)
        resolved.append(start)
        ctx.phases.extend(chosen.phases)
        adopt_check(ctx, chosen.check, chosen.check_from)
        cursor = chosen.window_end_m


def _with_altitudes(
    config: PlannerConfig, leg_lengths: list[float], path: Polyline
) -> tuple[Polyline, np.ndarray]:
    """The smoothed ``path`` with a point where each stop's leg ends, and the altitude at every point.

    Each stop's altitude is put where its leg ends along the path (the legs' lengths as planned,
    before their corners were rounded, scaled onto the rounded path, which rounding shortens only
    a little), linear in horizontal arc between. Rounding drops collinear points, so a waypoint on
    a straight stretch is put back: the 3-D leg changes direction there even where the plan does not.
    """
    if not config.stop_altitudes_m:
        return path, np.full(len(path.points_m), config.altitude_m)
    ends = np.cumsum([0.0, *leg_lengths])
    ends *= path.length_m / ends[-1] if ends[-1] > 0.0 else 1.0
    arc = np.union1d(path.arc_m, ends[1:-1])
    arc = arc[np.concatenate([[True], np.diff(arc) > 1e-6])]
    path = Polyline.through(path.at(arc))
    return path, np.interp(path.arc_m, ends, np.asarray(config.stop_altitudes_m, dtype=float))


def _backtrack(
    ctx: PlanningContext,
    resolved: list[tuple[int, Violation, float]],
    hold_until_m: float,
    reason: InfeasibleError,
) -> tuple[tuple[int, Violation, float], Candidate]:
    """Re-plan earlier stretches so that their topology is flown on until ``hold_until_m``.

    Tries the latest stretch first, then earlier ones (dropping the stretches after them), and
    raises ``reason`` when none can hold that long.
    """
    while resolved:
        start = resolved.pop()
        del ctx.phases[start[0] :]
        ctx.hold_until_m = hold_until_m
        try:
            chosen = _resolve(ctx, start[1], start[2])
        except InfeasibleError:
            continue
        finally:
            ctx.hold_until_m = 0.0
        return start, chosen
    raise reason


def _safe_samples(ctx: PlanningContext, check: RolloutCheck) -> np.ndarray:
    config = ctx.config
    ok_moves = np.all(check.clearance_m >= config.clearance_m - 1e-9, axis=1)
    ok_moves &= check.moving_separation_m >= config.moving_separation_m - 1e-9
    return np.concatenate([[True], ok_moves]) & (check.separation_m >= config.min_separation_m - 1e-9)


def _finish(ctx: PlanningContext, check: RolloutCheck) -> Plan:
    plan = plan_of(ctx, ctx.phases, cost=check.distance_flown_m())
    least = float(np.min(check.clearance_m)) if check.clearance_m.size else float("inf")
    if least >= ctx.cap_m:  # nothing within the checks' cap: measure the least clearance itself
        exact = check_positions(check.positions_m, check.s_m, ctx.field)
        least = float(np.min(exact.clearance_m)) if exact.clearance_m.size else float("inf")
    return replace(plan, min_clearance_m=least, min_separation_m=float(np.min(check.separation_m)))


def _resolve(ctx: PlanningContext, violation: Violation, cursor: float) -> Candidate:
    """Choose the topology that gets the swarm past ``violation`` (the least costly feasible candidate).

    The switch is tried first where the leader detects the obstacle, then later in steps of half
    a transition (a switch may have to wait until the formation change itself is clear), up to
    the point where the nominal formation stops being safe; and only when none of those works,
    at the earlier points where the obstacle is in sight across a bend of the path but farther
    along it than the detection range (see :func:`_trigger`).
    """
    what = describe_violation(ctx, violation)
    early, first = _trigger(ctx, violation, cursor)
    step = max(0.5 * ctx.config.transition_m, ctx.config.sample_step_m)
    first_outcomes: dict[str, Candidate | str] | None = None
    tries = np.arange(early, max(early, violation.s_m) + 1e-9, step)
    needed = tries >= first - 1e-9
    for trigger in np.concatenate([tries[needed], tries[~needed]]):
        outcomes = _candidates(ctx, violation, float(trigger), what)
        first_outcomes = first_outcomes or outcomes
        feasible = [c for c in outcomes.values() if isinstance(c, Candidate)]
        if feasible:
            window = grid_slice(ctx, float(trigger), max(c.window_end_m for c in feasible))
            discount = {True: 1.0, False: 1.0 - ctx.config.split_margin}
            best = min(feasible, key=lambda c: _effort(ctx, c, window) / discount[c.name == "line"])
            return best
    reasons = "; ".join(f"{name}: {outcome}" for name, outcome in (first_outcomes or {}).items())
    raise InfeasibleError(f"{what}, and no topology gets past it ({reasons})")


def _candidates(
    ctx: PlanningContext, violation: Violation, trigger: float, what: str
) -> dict[str, Candidate | str]:
    """Every candidate topology switching at ``trigger``: the candidate, or why it fails."""
    current = offsets_in_path_frame(ctx, ctx.phases[-1], trigger)
    builders = {"line": partial(line_candidate, ctx, violation, trigger, current, what)}
    for modes in SPLIT_MODES:
        builders[f"split ({modes[0]}/{modes[1]})"] = partial(
            split_candidate, ctx, violation, trigger, current, what, modes=modes
        )
    outcomes: dict[str, Candidate | str] = {}
    for name, build in builders.items():
        try:
            outcomes[name] = build()
        except InfeasibleError as reason:
            outcomes[name] = str(reason)
    return outcomes


def _effort(ctx: PlanningContext, candidate: Candidate, window: tuple[int, int]) -> float:
    """The candidate's cost over the window: total distance flown, or Σ ∫‖v‖² dt (m²/s).

    At cruise speed everyone flies the same time, so the energy differences come from the
    relative motion: formation changes (squared slot displacements over the transition time) and
    the catch-up a longer team path causes.
    """
    lo, hi = window
    first = candidate.check_from
    if first <= lo and hi <= first + len(candidate.check.s_m):  # rolled out for its check already
        positions = candidate.check.positions_m[lo - first : hi - first]
    else:
        positions = rollout_window(ctx, [*ctx.phases, *candidate.phases], lo, hi)
    steps = np.diff(positions, axis=0)
    if ctx.config.cost == "path_length":
        return float(np.sum(lengths(steps)))
    dt = np.diff(ctx.s_grid[lo:hi]) / ctx.config.cruise_speed_mps
    return float(np.sum(np.sum(steps**2, axis=(1, 2)) / dt))


def _trigger(ctx: PlanningContext, violation: Violation, cursor: float) -> tuple[float, float]:
    """Where the leader first sees the offending obstacle, and where it first needs to switch for it.

    The first is where the obstacle first comes within detection range (not before ``cursor``);
    the second is the same, but no farther along the path than the detection range before the
    place where the formation would break. Across a bend the obstacle is in sight long before
    the swarm gets to it: switching there, at a corner with no obstacle near, the swarm came back
    to its formation one transition later (its look-ahead clear) only to switch again (issue 11).
    """
    config = ctx.config
    along = max(cursor, violation.s_m - config.detection_range_m)
    if violation.obstacle < 0:
        return along, along
    s = ctx.s_grid[(ctx.s_grid >= cursor) & (ctx.s_grid <= violation.s_m)]
    distance = ctx.field.subset([violation.obstacle]).point_clearance(ctx.path.at(s))
    seen = s[distance <= config.detection_range_m]
    if not len(seen):
        return violation.s_m, violation.s_m
    later = seen[seen >= along - 1e-9]
    return float(seen[0]), float(later[0]) if len(later) else along
