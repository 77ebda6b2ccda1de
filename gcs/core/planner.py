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

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from itertools import pairwise
from typing import Any

import numpy as np

from gcs.core.obstacle_field import FloatArray, ObstacleField
from gcs.core.plan import OffsetFrame, Phase, Plan, PlanResult, Vec3
from gcs.core.plan_check import RolloutCheck, Violation, check_plan, rollout
from gcs.core.polyline import Polyline
from gcs.core.topology_switch import (
    assign_slots,
    file_edges,
    line_slots,
    rotation,
    stage_transition,
)
from gcs.core.visibility import shortest_path, smooth_corners
from protocols.errors import UserError
from protocols.graph import check_leader_paths


@dataclass(frozen=True)
class PlannerConfig:
    """What the planner needs from the mission (ENU metres, seconds, m/s).

    Attributes:
        sysids: the vehicles, in the order of ``nominal_offsets_m``.
        leader: sysid of the swarm leader.
        start_enu_m: where the leader's horizontal path starts (its position after the climb).
        goal_enu_m: the leader's goal.
        via_enu_m: waypoints the leader's path passes through, in order, before the goal.
        altitude_m: flight altitude (ENU z) given to every waypoint.
        nominal_offsets_m: per vehicle, its offset from the leader in the nominal formation
            (the leader's own is (0, 0)); ENU, or the path frame when ``rotate_with_heading``.
        spacing_m: the mission's separation: distance between neighbours in a file, and between
            the two files of a split.
        min_separation_m: least vehicle–vehicle distance allowed at any time, transitions included.
        safety_margin_m: least distance between a vehicle's body and an obstacle.
        vehicle_radius_m: vehicle radius (clearance from an obstacle centre line is margin + radius).
        detection_range_m: the leader "sees" an obstacle within this distance, and switches then.
        look_ahead_m: the nominal formation is restored only when it is clear this far ahead.
        cruise_speed_mps: speed along the paths.
        transition_time_s: time a formation change takes (the paper: 5 s to the line).
        rotate_with_heading: nominal offsets rotate with the leader's heading (path frame).
        nominal_name: name of the nominal formation (e.g. "diamond").
        nominal_edges: consensus edges of the nominal formation (sysid pairs); None gives every
            follower an edge to the leader.
        cost: what chooses between feasible topologies: "path_length" (total distance flown by
            all vehicles) or "energy" (Σ ∫‖v‖² dt, the kinetic effort of the relative motion).
        split_margin: a split into teams is taken only when it costs at least this fraction less
            than the best single-team candidate: teams do not share states, so a split must pay
            for the robustness it gives up.
        turn_radius_m: corner rounding radius wanted on the paths.
        path_tolerance_m: how far a path may stray outside the inflated obstacles (polygonal
            approximation of circles).
        sample_step_m: arc-length step of the safety check.
    """

    sysids: tuple[int, ...]
    leader: int
    start_enu_m: tuple[float, float]
    goal_enu_m: tuple[float, float]
    altitude_m: float
    nominal_offsets_m: tuple[tuple[float, float], ...]
    spacing_m: float
    min_separation_m: float
    safety_margin_m: float
    vehicle_radius_m: float
    detection_range_m: float
    look_ahead_m: float
    cruise_speed_mps: float
    transition_time_s: float = 5.0
    rotate_with_heading: bool = False
    nominal_name: str = "nominal"
    nominal_edges: tuple[tuple[int, int], ...] | None = None
    via_enu_m: tuple[tuple[float, float], ...] = ()
    cost: str = "path_length"
    split_margin: float = 0.05
    turn_radius_m: float = 5.0
    path_tolerance_m: float = 0.25
    sample_step_m: float = 0.25

    @property
    def clearance_m(self) -> float:
        """Least distance from a vehicle's centre to an obstacle surface, metres."""
        return self.safety_margin_m + self.vehicle_radius_m

    @property
    def transition_m(self) -> float:
        """Leader travel during one formation change, metres."""
        return self.transition_time_s * self.cruise_speed_mps


# Paths are planned this much wider than the clearance, so that the safety check, which samples
# them by arc length and so cuts their corners by a few millimetres, finds them clear.
_PLANNING_ALLOWANCE_M = 0.05


class _InfeasibleError(Exception):
    """Raised inside the planner when no plan exists; turned into a PlanResult."""


@dataclass
class _Context:
    """Per-mission working state shared by the planner's steps."""

    config: PlannerConfig
    field: ObstacleField
    path: Polyline
    s_grid: FloatArray
    nominal_phase: Phase
    nominal_clear: np.ndarray  # (T,) nominal formation safe at each sample
    descriptions: tuple[str, ...]
    phases: list[Phase] = field(default_factory=list)
    hold_until_m: float = 0.0  # earliest return to the nominal formation allowed (back-tracking)
    team_paths: dict[tuple[float, float, int], Polyline | str] = field(default_factory=dict)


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
    _validate(config)
    try:
        return PlanResult(plan=_plan(config, ObstacleField.from_obstacles(obstacles)))
    except _InfeasibleError as reason:
        return PlanResult(plan=None, problem=f"no feasible path: {reason}")


def _validate(config: PlannerConfig) -> None:
    if config.leader not in config.sysids:
        raise UserError(f"planner: leader {config.leader} is not one of the vehicles {list(config.sysids)}.")
    if len(config.nominal_offsets_m) != len(config.sysids):
        raise UserError(
            f"planner: nominal_offsets_m has {len(config.nominal_offsets_m)} entries for "
            f"{len(config.sysids)} vehicles; give one offset per vehicle."
        )
    leader_offset = config.nominal_offsets_m[config.sysids.index(config.leader)]
    if np.linalg.norm(leader_offset) > 1e-9:
        raise UserError(f"planner: the leader's nominal offset must be (0, 0), not {leader_offset}.")
    if not 0.0 <= config.split_margin < 1.0:
        raise UserError(f"planner: split_margin must be in [0, 1), got {config.split_margin}.")
    if config.cost not in ("path_length", "energy"):
        raise UserError(f"planner: cost must be 'path_length' or 'energy', not {config.cost!r}.")
    for name in ("spacing_m", "cruise_speed_mps", "transition_time_s", "sample_step_m", "path_tolerance_m"):
        if getattr(config, name) <= 0.0:
            raise UserError(f"planner: {name} must be positive, got {getattr(config, name)}.")
    if config.spacing_m < config.min_separation_m:
        raise UserError(
            f"planner: spacing_m ({config.spacing_m} m) is below min_separation_m "
            f"({config.min_separation_m} m); a single file could not keep the separation."
        )


def _plan(config: PlannerConfig, full_field: ObstacleField) -> Plan:
    clearance = config.clearance_m
    stops = [np.asarray(p, dtype=float) for p in (config.start_enu_m, *config.via_enu_m, config.goal_enu_m)]
    labels = ["start", *(f"waypoint {k + 1}" for k in range(len(config.via_enu_m))), "goal"]
    for label, point in zip(labels, stops, strict=True):
        value, source = full_field.point_clearance_and_source(point[None])
        if value[0] < clearance:
            raise _InfeasibleError(
                f"the leader's {label} ({point[0]:g}, {point[1]:g}) is {value[0]:.2f} m from "
                f"{full_field.descriptions[source[0]]}, less than the clearance {clearance:g} m"
            )
    planning = clearance + _PLANNING_ALLOWANCE_M
    legs = []
    for a, b in pairwise(stops):
        leg = shortest_path(a, b, full_field, planning, config.path_tolerance_m)
        if leg is None:
            raise _InfeasibleError(
                f"no collision-free path for the leader from ({a[0]:g}, {a[1]:g}) to "
                f"({b[0]:g}, {b[1]:g}) keeping {clearance:g} m from every obstacle"
            )
        legs.append(leg if not legs else leg[1:])
    raw = np.vstack(legs)
    path = Polyline.through(smooth_corners(raw, full_field, planning, config.turn_radius_m))
    count = len(config.sysids)
    reach = (count + 1) * config.spacing_m + float(np.max(np.linalg.norm(config.nominal_offsets_m, axis=1)))
    field = full_field.near_polyline(path.points_m, reach + clearance)
    hover_m = config.transition_m * (2 * count + 2)
    s_grid = _grid(0.0, path.length_m + hover_m, config.sample_step_m)
    nominal = _nominal_phase(config, path, 0.0, np.arange(count), "start of the mission")
    ctx = _Context(
        config=config,
        field=field,
        path=path,
        s_grid=s_grid,
        nominal_phase=nominal,
        nominal_clear=np.zeros(len(s_grid), dtype=bool),
        descriptions=full_field.descriptions,
        phases=[nominal],
    )
    base = _plan_of(ctx, [nominal])
    ctx.nominal_clear = _safe_samples(ctx, check_plan(base, field, s_grid))
    cursor = 0.0
    resolved: list[tuple[int, Violation, float]] = []  # (phases before, violation, cursor) per stretch
    while True:
        check = check_plan(_plan_of(ctx, ctx.phases), field, s_grid)
        violation = check.first_violation(config.sysids, clearance, config.min_separation_m, cursor)
        if violation is None:
            return _finish(ctx, check)
        try:
            start = (len(ctx.phases), violation, cursor)
            phases, cursor = _resolve(ctx, violation, cursor)
        except _InfeasibleError as later:
            start, phases, cursor = _backtrack(ctx, resolved, _blocked_end(ctx, violation.s_m), later)
        resolved.append(start)
        ctx.phases.extend(phases)


def _backtrack(
    ctx: _Context, resolved: list[tuple[int, Violation, float]], hold_until_m: float, reason: _InfeasibleError
) -> tuple[tuple[int, Violation, float], list[Phase], float]:
    """Re-plan earlier stretches so that their topology is flown on until ``hold_until_m``.

    Tries the latest stretch first, then earlier ones (dropping the stretches after them), and
    raises ``reason`` when none can hold that long.
    """
    while resolved:
        start = resolved.pop()
        del ctx.phases[start[0] :]
        ctx.hold_until_m = hold_until_m
        try:
            phases, cursor = _resolve(ctx, start[1], start[2])
        except _InfeasibleError:
            continue
        finally:
            ctx.hold_until_m = 0.0
        return start, phases, cursor
    raise reason


def _grid(s_from: float, s_to: float, step: float) -> FloatArray:
    return np.linspace(s_from, s_to, max(2, int(np.ceil((s_to - s_from) / step)) + 1))


def _plan_of(ctx: _Context, phases: Sequence[Phase], cost: float = 0.0) -> Plan:
    config = ctx.config
    return Plan(
        sysids=config.sysids,
        leader=config.leader,
        altitude_m=config.altitude_m,
        cruise_speed_mps=config.cruise_speed_mps,
        transition_m=config.transition_m,
        leader_path_enu_m=_lift(ctx.path.points_m, config.altitude_m),
        phases=tuple(phases),
        cost_m=cost,
    )


def _lift(points_xy: FloatArray, altitude_m: float) -> tuple[Vec3, ...]:
    return tuple((float(x), float(y), float(altitude_m)) for x, y in points_xy)


def _safe_samples(ctx: _Context, check: RolloutCheck) -> np.ndarray:
    config = ctx.config
    ok_clear = np.concatenate([[True], np.all(check.clearance_m >= config.clearance_m - 1e-9, axis=1)])
    return ok_clear & (check.separation_m >= config.min_separation_m - 1e-9)


def _finish(ctx: _Context, check: RolloutCheck) -> Plan:
    plan = _plan_of(ctx, ctx.phases, cost=check.distance_flown_m())
    return replace(
        plan,
        min_clearance_m=float(np.min(check.clearance_m)) if check.clearance_m.size else float("inf"),
        min_separation_m=float(np.min(check.separation_m)),
    )


# --- formations -------------------------------------------------------------------------------


def _nominal_frame(config: PlannerConfig) -> OffsetFrame:
    return "path" if config.rotate_with_heading else "enu"


def _nominal_edges(config: PlannerConfig, slot_of: np.ndarray) -> tuple[tuple[int, int], ...]:
    """The nominal edges, carried over to the vehicles now holding each nominal slot."""
    sysids = config.sysids
    vehicle_at_slot = {int(slot): sysids[v] for v, slot in enumerate(slot_of)}
    if config.nominal_edges is None:
        leader_slot = sysids.index(config.leader)
        pairs = [(leader_slot, k) for k in range(len(sysids)) if k != leader_slot]
    else:
        pairs = [(sysids.index(a), sysids.index(b)) for a, b in config.nominal_edges]
    return tuple(sorted({_edge(vehicle_at_slot[a], vehicle_at_slot[b]) for a, b in pairs}))


def _edge(a: int, b: int) -> tuple[int, int]:
    return (a, b) if a < b else (b, a)


def _phase(
    ctx: _Context,
    formation: str,
    trigger_s_m: float,
    *,
    teams: Sequence[Sequence[int]],
    offsets: np.ndarray,
    frame: OffsetFrame | Sequence[OffsetFrame],
    edges: Sequence[tuple[int, int]],
    cause: str,
    team_waypoints: dict[int, FloatArray] | None = None,
) -> Phase:
    """Build a phase from vehicle indices (team lists, head first) and check its topology.

    Args:
        offsets: (N, 2) per vehicle index, relative to its team's head.
    """
    config = ctx.config
    sysids = config.sysids
    team_of = {sysids[v]: t for t, members in enumerate(teams) for v in members}
    leader_of_team = {t: sysids[members[0]] for t, members in enumerate(teams)}
    edge_tuple = tuple(sorted({_edge(a, b) for a, b in edges}))
    local = {sysids[v]: k for members in teams for k, v in enumerate(members)}
    for t, members in enumerate(teams):
        member_ids = {sysids[v] for v in members}
        inner = [(local[a], local[b]) for a, b in edge_tuple if a in member_ids and b in member_ids]
        if not check_leader_paths(len(members), inner, [0]).ok:
            raise _InfeasibleError(
                f"formation {formation!r}: team {t} has a vehicle with no path to its leader"
            )
    position = ctx.path.at(min(trigger_s_m, ctx.path.length_m))
    return Phase(
        formation=formation,
        trigger_s_m=float(trigger_s_m),
        trigger_enu_m=(float(position[0]), float(position[1]), float(config.altitude_m)),
        team_of=team_of,
        leader_of_team=leader_of_team,
        offsets_m={sysids[v]: (float(x), float(y), 0.0) for v, (x, y) in enumerate(offsets)},
        offsets_frame=dict(enumerate([frame] * len(teams) if isinstance(frame, str) else frame)),
        edges=edge_tuple,
        team_waypoints_enu_m={t: _lift(w, config.altitude_m) for t, w in (team_waypoints or {}).items()},
        cause=cause,
    )


def _nominal_phase(
    config: PlannerConfig, path: Polyline, trigger_s_m: float, slot_of: np.ndarray, cause: str
) -> Phase:
    """The nominal formation with vehicle ``v`` in nominal slot ``slot_of[v]``."""
    sysids = config.sysids
    offsets = np.asarray(config.nominal_offsets_m, dtype=float)[slot_of]
    position = path.at(min(trigger_s_m, path.length_m))
    return Phase(
        formation=config.nominal_name,
        trigger_s_m=float(trigger_s_m),
        trigger_enu_m=(float(position[0]), float(position[1]), float(config.altitude_m)),
        team_of=dict.fromkeys(sysids, 0),
        leader_of_team={0: config.leader},
        offsets_m={sysids[v]: (float(x), float(y), 0.0) for v, (x, y) in enumerate(offsets)},
        offsets_frame={0: _nominal_frame(config)},
        edges=_nominal_edges(config, slot_of),
        team_waypoints_enu_m={},
        cause=cause,
    )


def _offsets_in_path_frame(ctx: _Context, phase: Phase, s_m: float) -> np.ndarray:
    """A single-team phase's offsets (N, 2) expressed in the leader's path frame at ``s_m``."""
    offsets = np.array([phase.offsets_m[sysid][:2] for sysid in ctx.config.sysids], dtype=float)
    if phase.offsets_frame[0] == "path":
        return offsets
    return offsets @ rotation(float(ctx.path.heading(s_m)))


def _staged(
    ctx: _Context,
    current: np.ndarray,
    target: np.ndarray,
    s_from: float,
    *,
    name: str,
    make_phase: Callable[[str, float, np.ndarray, bool], Phase],
) -> list[Phase]:
    """Phases of a staged transition from ``current`` to ``target`` (path-frame offsets).

    ``make_phase(formation, trigger_s, offsets, is_last)`` builds each stage's phase.
    """
    stages = stage_transition(current, target, ctx.config.min_separation_m)
    if stages is None:
        raise _InfeasibleError(
            f"no order of straight moves reaches the {name} slots keeping the minimum separation"
        )
    phases = []
    for k, offsets in enumerate(stages):
        last = k == len(stages) - 1
        label = name if last else f"{name} stage {k + 1}/{len(stages)}"
        phases.append(make_phase(label, s_from + k * ctx.config.transition_m, offsets, last))
    return phases


# --- resolving a blocked stretch --------------------------------------------------------------


@dataclass(frozen=True)
class _Candidate:
    name: str
    phases: tuple[Phase, ...]
    window_end_m: float


def _resolve(ctx: _Context, violation: Violation, cursor: float) -> tuple[list[Phase], float]:
    """Choose the topology that gets the swarm past ``violation``; return its phases and window end.

    The switch is tried first where the leader detects the obstacle, then later in steps of half
    a transition (a switch may have to wait until the formation change itself is clear), up to
    the point where the nominal formation stops being safe.
    """
    what = _describe(ctx, violation)
    first = _trigger(ctx, violation, cursor)
    step = max(0.5 * ctx.config.transition_m, ctx.config.sample_step_m)
    first_outcomes: dict[str, _Candidate | str] | None = None
    for trigger in np.arange(first, max(first, violation.s_m) + 1e-9, step):
        outcomes = _candidates(ctx, violation, float(trigger), what)
        first_outcomes = first_outcomes or outcomes
        feasible = [c for c in outcomes.values() if isinstance(c, _Candidate)]
        if feasible:
            common_end = max(c.window_end_m for c in feasible)
            window = ctx.s_grid[(ctx.s_grid >= trigger) & (ctx.s_grid <= common_end)]
            discount = {True: 1.0, False: 1.0 - ctx.config.split_margin}
            best = min(feasible, key=lambda c: _effort(ctx, c, window) / discount[c.name == "line"])
            return list(best.phases), best.window_end_m
    reasons = "; ".join(f"{name}: {outcome}" for name, outcome in (first_outcomes or {}).items())
    raise _InfeasibleError(f"{what}, and no topology gets past it ({reasons})")


def _candidates(
    ctx: _Context, violation: Violation, trigger: float, what: str
) -> dict[str, _Candidate | str]:
    """Every candidate topology switching at ``trigger``: the candidate, or why it fails."""
    current = _offsets_in_path_frame(ctx, ctx.phases[-1], trigger)
    builders = {"line": partial(_line_candidate, ctx, violation, trigger, current, what)}
    for modes in _SPLIT_MODES:
        builders[f"split ({modes[0]}/{modes[1]})"] = partial(
            _split_candidate, ctx, violation, trigger, current, what, modes=modes
        )
    outcomes: dict[str, _Candidate | str] = {}
    for name, build in builders.items():
        try:
            outcomes[name] = build()
        except _InfeasibleError as reason:
            outcomes[name] = str(reason)
    return outcomes


def _effort(ctx: _Context, candidate: _Candidate, window: FloatArray) -> float:
    """The candidate's cost over the window: total distance flown, or Σ ∫‖v‖² dt (m²/s).

    At cruise speed everyone flies the same time, so the energy differences come from the
    relative motion: formation changes (squared slot displacements over the transition time) and
    the catch-up a longer team path causes.
    """
    positions = rollout(_plan_of(ctx, [*ctx.phases, *candidate.phases]), window)
    steps = np.diff(positions, axis=0)
    if ctx.config.cost == "path_length":
        return float(np.sum(np.linalg.norm(steps, axis=-1)))
    dt = np.diff(window) / ctx.config.cruise_speed_mps
    return float(np.sum(np.sum(steps**2, axis=(1, 2)) / dt))


def _describe(ctx: _Context, violation: Violation) -> str:
    x, y = violation.position_m
    if violation.what == "separation":
        a, b = violation.sysids
        return f"vehicles {a} and {b} would come {violation.value_m:.2f} m apart near ({x:.1f}, {y:.1f})"
    return (
        f"vehicle {violation.sysids[0]} would pass {violation.value_m:.2f} m from "
        f"{ctx.descriptions[violation.obstacle]} near ({x:.1f}, {y:.1f})"
    )


def _trigger(ctx: _Context, violation: Violation, cursor: float) -> float:
    """Where the leader first has the offending obstacle within detection range (not before ``cursor``)."""
    config = ctx.config
    s = ctx.s_grid[(ctx.s_grid >= cursor) & (ctx.s_grid <= violation.s_m)]
    if violation.obstacle < 0:
        return max(cursor, violation.s_m - config.detection_range_m)
    distance = ctx.field.subset([violation.obstacle]).point_clearance(ctx.path.at(s))
    seen = np.flatnonzero(distance <= config.detection_range_m)
    return float(s[seen[0]]) if len(seen) else violation.s_m


def _line_candidate(
    ctx: _Context, violation: Violation, trigger: float, current: np.ndarray, what: str
) -> _Candidate:
    config = ctx.config
    count = len(config.sysids)
    leader = config.sysids.index(config.leader)
    slots = line_slots(count, config.spacing_m)
    slot_of = assign_slots(current, slots, leader)
    target = slots[slot_of]
    order = [int(v) for v in np.argsort(slot_of)]
    edges = [(config.sysids[a], config.sysids[b]) for a, b in file_edges(order)]
    cause = f"{what}: single file behind the leader"

    def make(label: str, s: float, offsets: np.ndarray, last: bool) -> Phase:
        frame = "trail" if last else "path"
        return _phase(ctx, label, s, teams=[order], offsets=offsets, frame=frame, edges=edges, cause=cause)

    switch = _staged(ctx, current, target, trigger, name="line", make_phase=make)
    hold_from = trigger + len(switch) * config.transition_m
    return _with_return(ctx, "line", switch, hold_from, trigger)


# How each team of a split keeps station: "file" (single file trailing its leader along its path)
# or "hold" (the offsets it had at the split, fixed in ENU). Main team first.
_SPLIT_MODES = (("file", "file"), ("hold", "file"), ("file", "hold"), ("hold", "hold"))


def _split_candidate(
    ctx: _Context,
    violation: Violation,
    trigger: float,
    current: np.ndarray,
    what: str,
    *,
    modes: tuple[str, str],
) -> _Candidate:
    """Two teams: the leader's, in file on its path, and one on the obstacle's other side.

    The split happens in place: the vehicles on the obstacle's side form the second team, led by
    its front-most member, which flies its own path from where it is; each team closes up into a
    file behind its leader (slots by ``linear_sum_assignment``). When the second team's leader has
    flown its path the teams re-merge, holding their relative positions, and the nominal
    formation returns once the look-ahead is clear.
    """
    config = ctx.config
    sysids = config.sysids
    if len(sysids) < 3:
        raise _InfeasibleError("fewer than three vehicles cannot form two teams")
    leader = sysids.index(config.leader)
    side = _obstacle_side(ctx, violation)
    # Sides and fronts are judged along the stretch's overall direction, not the path's first bend.
    chord = ctx.path.at(_blocked_end(ctx, violation.s_m)) - ctx.path.at(trigger)
    course = float(np.arctan2(chord[1], chord[0]))
    along = current @ rotation(float(ctx.path.heading(trigger))).T @ rotation(course)
    others = sorted((v for v in range(len(sysids)) if v != leader), key=lambda v: -side * along[v, 1])
    side_team = others[: len(sysids) // 2]
    main_team = [leader] + [v for v in others if v not in side_team]
    head = max(side_team, key=lambda v: (along[v, 0], side * along[v, 1]))
    side_team = [head] + [v for v in side_team if v != head]
    offsets = np.zeros_like(current)
    files = []
    to_enu = rotation(float(ctx.path.heading(trigger))).T
    for members, mode in zip((main_team, side_team), modes, strict=True):
        rel = current[members] - current[members[0]]
        slot_of = assign_slots(rel, line_slots(len(members), config.spacing_m), 0)
        offsets[members] = (
            line_slots(len(members), config.spacing_m)[slot_of] if mode == "file" else rel @ to_enu
        )
        files.append([members[k] for k in np.argsort(slot_of)])
    frames = tuple("trail" if mode == "file" else "enu" for mode in modes)
    file_pairs = [(sysids[a], sysids[b]) for f in files for a, b in file_edges(f)]
    cause = f"{what}: two teams passing on either side"
    key = (violation.s_m, trigger, head)
    if key not in ctx.team_paths:  # the same for every station-keeping mode
        try:
            ctx.team_paths[key] = _team_path(ctx, violation, trigger, head)
        except _InfeasibleError as reason:
            ctx.team_paths[key] = str(reason)
    team_path = ctx.team_paths[key]
    if isinstance(team_path, str):
        raise _InfeasibleError(team_path)
    split = _phase(
        ctx,
        "split",
        trigger,
        teams=files,
        offsets=offsets,
        frame=frames,
        edges=file_pairs,
        cause=cause,
        team_waypoints={1: team_path.points_m},
    )
    s_merge = trigger + team_path.length_m
    merged = _relative_path_frame(ctx, [*ctx.phases, split], s_merge)
    merge_cause = (
        f"team 1 (leader {sysids[head]}) has passed {ctx.descriptions[violation.obstacle]}: teams re-merge"
    )
    merge = _phase(
        ctx,
        "merged",
        s_merge,
        teams=[files[0] + files[1]],
        offsets=merged,
        frame="path",
        edges=[*file_pairs, (config.leader, sysids[head])],
        cause=merge_cause,
    )
    return _with_return(ctx, "split", [split, merge], s_merge + config.transition_m, trigger)


def _obstacle_side(ctx: _Context, violation: Violation) -> float:
    """+1 when the offending vehicle is left of the leader's path (path frame y > 0), else −1."""
    point = np.asarray(violation.position_m)
    samples = ctx.s_grid[ctx.s_grid <= ctx.path.length_m]
    nearest = samples[int(np.argmin(np.linalg.norm(ctx.path.at(samples) - point, axis=1)))]
    heading = float(ctx.path.heading(nearest))
    rel = point - ctx.path.at(nearest)
    lateral = -np.sin(heading) * rel[0] + np.cos(heading) * rel[1]
    return 1.0 if lateral >= 0.0 else -1.0


def _team_path(ctx: _Context, violation: Violation, s_split: float, head: int) -> Polyline:
    """The second team's path: from its leader's position, round the obstacle's far side, to its slot.

    The leader's path over the stretch is added as a virtual wall (inflated to the minimum
    separation) so that the team keeps to its own side and away from the leader's team.
    """
    config = ctx.config
    clearance = config.clearance_m
    rejoin = min(_blocked_end(ctx, violation.s_m) + config.transition_m, ctx.path.length_m)
    if rejoin <= s_split:
        raise _InfeasibleError("the obstacle is passed before the teams could split")
    start = rollout(_plan_of(ctx, ctx.phases), np.array([s_split]))[0, head]
    heading = float(ctx.path.heading(rejoin))
    end = (
        ctx.path.at(rejoin) + rotation(heading) @ _offsets_in_path_frame(ctx, ctx.nominal_phase, rejoin)[head]
    )
    wall = ctx.path.at(_grid(s_split, rejoin, 1.0))
    wall_radius = max(config.min_separation_m - clearance, 0.0)
    field = ctx.field.with_capsules(wall[:-1], wall[1:], wall_radius, "the leader's team")
    planning = clearance + _PLANNING_ALLOWANCE_M
    raw = shortest_path(start, end, field, planning, config.path_tolerance_m)
    if raw is None:
        raise _InfeasibleError("no path for a second team on the obstacle's other side")
    return Polyline.through(smooth_corners(raw, field, planning, config.turn_radius_m))


def _blocked_end(ctx: _Context, s_m: float) -> float:
    """End of the stretch from ``s_m`` on where the nominal formation is not clear over the look-ahead."""
    ahead = int(np.ceil(ctx.config.look_ahead_m / ctx.config.sample_step_m))
    clear = ctx.nominal_clear
    for k in range(int(np.searchsorted(ctx.s_grid, s_m)), len(clear)):
        if np.all(clear[k : k + ahead + 1]):
            return float(ctx.s_grid[k])
    return float(ctx.s_grid[-1])


def _with_return(
    ctx: _Context, name: str, switch: list[Phase], hold_from: float, trigger: float
) -> _Candidate:
    """Complete a candidate with the earliest safe return to the nominal formation.

    The return starts at the first point from ``hold_from`` on where the nominal formation is
    clear from there to the look-ahead beyond the end of the return (so that it is not left again
    at once) and the whole candidate, return included, rolls out safely.
    """
    config = ctx.config
    step = max(4 * config.sample_step_m, 1.0)
    ahead = int(np.ceil(config.look_ahead_m / config.sample_step_m))
    last_start = ctx.s_grid[-1] - (len(config.sysids) + 1) * config.transition_m
    for s_ret in np.arange(max(hold_from, ctx.hold_until_m), last_start, step):
        k = int(np.searchsorted(ctx.s_grid, s_ret))
        if not np.all(ctx.nominal_clear[k : k + ahead + 1]):
            continue
        back = _return_phases(
            ctx, _relative_path_frame(ctx, [*ctx.phases, *switch], float(s_ret)), float(s_ret), name
        )
        if back is None:
            continue
        end = float(s_ret) + len(back) * config.transition_m
        if not np.all(ctx.nominal_clear[k : int(np.searchsorted(ctx.s_grid, end + config.look_ahead_m)) + 1]):
            continue  # the nominal formation would have to be left again right after the return
        phases = [*ctx.phases, *switch, *back]
        window = ctx.s_grid[
            (ctx.s_grid >= trigger - config.sample_step_m) & (ctx.s_grid <= end + config.sample_step_m)
        ]
        check = check_plan(_plan_of(ctx, phases), ctx.field, window)
        violation = check.first_violation(config.sysids, config.clearance_m, config.min_separation_m, trigger)
        if violation is None:
            return _Candidate(name=name, phases=(*switch, *back), window_end_m=end)
        if violation.s_m < s_ret:
            raise _InfeasibleError(f"the {name} formation is not safe either: {_describe(ctx, violation)}")
    raise _InfeasibleError(
        f"the swarm cannot return from the {name} formation to {config.nominal_name} before the end"
    )


def _relative_path_frame(ctx: _Context, phases: Sequence[Phase], s_m: float) -> np.ndarray:
    """Where ``phases`` put every vehicle at ``s_m``, relative to the leader, in its path frame (N, 2)."""
    at = rollout(_plan_of(ctx, phases), np.array([s_m]))[0]
    leader = ctx.config.sysids.index(ctx.config.leader)
    return (at - at[leader]) @ rotation(float(ctx.path.heading(min(s_m, ctx.path.length_m))))


def _return_phases(ctx: _Context, hold: np.ndarray, s_ret: float, name: str) -> list[Phase] | None:
    """Staged phases from where the vehicles are (``hold``, path frame) to the nominal formation."""
    config = ctx.config
    heading = float(ctx.path.heading(min(s_ret, ctx.path.length_m)))
    nominal = np.asarray(config.nominal_offsets_m, dtype=float)
    nominal_pf = nominal if config.rotate_with_heading else nominal @ rotation(heading)
    leader = config.sysids.index(config.leader)
    slot_of = assign_slots(hold, nominal_pf, leader, leader_slot=leader)
    stages = stage_transition(hold, nominal_pf[slot_of], config.min_separation_m)
    if stages is None:
        return None
    cause = f"look-ahead of {config.look_ahead_m:g} m clear: back from {name} to {config.nominal_name}"
    edges = _nominal_edges(config, slot_of)
    everyone = [leader] + [v for v in range(len(config.sysids)) if v != leader]
    phases = [
        _phase(
            ctx,
            f"{config.nominal_name} stage {k + 1}/{len(stages)}",
            s_ret + k * config.transition_m,
            teams=[everyone],
            offsets=offsets,
            frame="path",
            edges=edges,
            cause=cause,
        )
        for k, offsets in enumerate(stages[:-1])
    ]
    phases.append(
        _nominal_phase(config, ctx.path, s_ret + (len(stages) - 1) * config.transition_m, slot_of, cause)
    )
    return phases
