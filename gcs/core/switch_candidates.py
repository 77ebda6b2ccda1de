"""The candidate topologies for a blocked stretch: a single file, or a split into two teams.

Each candidate switches at a given point, is completed by the earliest safe return to the
nominal formation (:func:`with_return`), and is rolled out whole before it is offered; the
planner (:mod:`gcs.core.planner`) then chooses between the feasible ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.core.plan import Phase
from gcs.core.plan_building import (
    PLANNING_ALLOWANCE_M,
    InfeasibleError,
    PlanningContext,
    altitude_at,
    blocked_end,
    describe_violation,
    grid,
    make_phase,
    nominal_clear_between,
    nominal_edges,
    nominal_phase,
    staged_phases,
)
from gcs.core.plan_check import RolloutCheck, Violation, check_positions
from gcs.core.plan_rollouts import (
    POINTS_AHEAD,
    GrowingCheck,
    check_window,
    continue_check,
    grid_slice,
    relative_path_frame,
    rollout_point,
    rollout_window,
)
from gcs.core.polyline import Polyline, drop_collinear
from gcs.core.topology_switch import assign_slots, file_edges, line_slots, rotation, stage_transition
from gcs.core.visibility import shortest_path, smooth_corners
from protocols.geometry import lengths


@dataclass(frozen=True)
class Candidate:
    """A feasible topology for a stretch: its phases (after the committed ones) and their check.

    Attributes:
        name: "line" or "split".
        phases: the switch, the return and everything between.
        window_end_m: arc length where the return is complete.
        check: the rollout check of the committed phases and these on ``s_grid[check_from:]``
            (as far as measured), which the planner keeps when it commits them.
        check_from: grid index of the check's first sample.
    """

    name: str
    phases: tuple[Phase, ...]
    window_end_m: float
    check: RolloutCheck
    check_from: int


def line_candidate(
    ctx: PlanningContext, violation: Violation, trigger: float, current: np.ndarray, what: str
) -> Candidate:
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
        return make_phase(
            ctx, label, s, teams=[order], offsets=offsets, frame=frame, edges=edges, cause=cause
        )

    switch = staged_phases(ctx, current, target, trigger, name="line", make_phase=make)
    hold_from = max(trigger + len(switch) * config.transition_m, violation.s_m)
    return with_return(ctx, "line", switch, hold_from, trigger)


# How each team of a split keeps station: "file" (single file trailing its leader along its path)
# or "hold" (the offsets it had at the split, fixed in ENU). Main team first.
SPLIT_MODES = (("file", "file"), ("hold", "file"), ("file", "hold"), ("hold", "hold"))


def split_candidate(
    ctx: PlanningContext,
    violation: Violation,
    trigger: float,
    current: np.ndarray,
    what: str,
    *,
    modes: tuple[str, str],
) -> Candidate:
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
        raise InfeasibleError("fewer than three vehicles cannot form two teams")
    leader = sysids.index(config.leader)
    side = obstacle_side(ctx, violation)
    # Sides and fronts are judged along the stretch's overall direction, not the path's first bend.
    chord = ctx.path.at(blocked_end(ctx, violation.s_m)) - ctx.path.at(trigger)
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
            ctx.team_paths[key] = second_team_path(ctx, violation, trigger, head)
        except InfeasibleError as reason:
            ctx.team_paths[key] = str(reason)
    team_path = ctx.team_paths[key]
    if isinstance(team_path, str):
        raise InfeasibleError(team_path)
    split = make_phase(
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
    merged = relative_path_frame(ctx, [*ctx.phases, split], s_merge)
    merge_cause = (
        f"team 1 (leader {sysids[head]}) has passed {ctx.descriptions[violation.obstacle]}: teams re-merge"
    )
    merge = make_phase(
        ctx,
        "merged",
        s_merge,
        teams=[files[0] + files[1]],
        offsets=merged,
        frame="path",
        edges=[*file_pairs, (config.leader, sysids[head])],
        cause=merge_cause,
    )
    hold_from = max(s_merge + config.transition_m, violation.s_m)
    return with_return(ctx, "split", [split, merge], hold_from, trigger)


def obstacle_side(ctx: PlanningContext, violation: Violation) -> float:
    """+1 when the offending vehicle is left of the leader's path (path frame y > 0), else −1."""
    point = np.asarray(violation.position_m)
    samples, on_path = ctx.path_samples
    nearest = samples[int(np.argmin(lengths(on_path - point)))]
    heading = float(ctx.path.heading(nearest))
    rel = point - ctx.path.at(nearest)
    lateral = -np.sin(heading) * rel[0] + np.cos(heading) * rel[1]
    return 1.0 if lateral >= 0.0 else -1.0


def second_team_path(ctx: PlanningContext, violation: Violation, s_split: float, head: int) -> Polyline:
    """The second team's path: from its leader's position, round the obstacle's far side, to its slot.

    The team rejoins at its leader's nominal slot one transition past the end of the blocked
    stretch (where the nominal formation is clear for the look-ahead again, so beyond the far end
    of an obstacle however long it is along the path), or at the first point after that where the
    slot is clear of every inflated obstacle; the planner's obstacles are prisms of unbounded
    height, so a slot clear in the plane is clear at any altitude the team flies. The leader's
    path over the stretch is added as a virtual wall (inflated to the minimum separation) so that
    the team keeps to its own side and away from the leader's team.
    """
    config = ctx.config
    clearance = config.clearance_m
    planning = clearance + PLANNING_ALLOWANCE_M
    rejoin = _rejoin_point(ctx, blocked_end(ctx, violation.s_m) + config.transition_m, head, planning)
    if rejoin is None:
        raise InfeasibleError("no clear point for the second team to rejoin before the end of the path")
    if rejoin[0] <= s_split:
        raise InfeasibleError("the obstacle is passed before the teams could split")
    s_rejoin, end = rejoin
    start = rollout_point(ctx, ctx.phases, s_split)[head]
    wall = drop_collinear(ctx.path.at(grid(s_split, s_rejoin, 1.0)))
    wall_radius = max(config.moving_separation_m - clearance, 0.0)
    field = ctx.field.with_capsules(wall[:-1], wall[1:], wall_radius, "the leader's team")
    raw = shortest_path(start, end, field, planning, config.path_tolerance_m)
    if raw is None:
        raise InfeasibleError("no path for a second team on the obstacle's other side")
    return Polyline.through(smooth_corners(raw, field, planning, config.turn_radius_m))


def _rejoin_point(
    ctx: PlanningContext, s_from_m: float, head: int, clearance_m: float
) -> tuple[float, np.ndarray] | None:
    """The first arc length from ``s_from_m`` (on the sample grid, up to the path's end) where the
    nominal slot of vehicle ``head`` keeps ``clearance_m`` from every obstacle, and that slot (ENU)."""
    s = ctx.path_samples[0]
    s = np.concatenate([s[s >= s_from_m], [ctx.path.length_m]])
    offsets = np.asarray(ctx.nominal_phase.offsets_m[ctx.config.sysids[head]][:2], dtype=float)
    position, heading = ctx.path.at_and_heading(s)
    if ctx.nominal_phase.offsets_frame[0] == "path":
        c, n = np.cos(heading), np.sin(heading)
        slots = position + np.column_stack([c * offsets[0] - n * offsets[1], n * offsets[0] + c * offsets[1]])
    else:
        slots = position + offsets
    clear = np.flatnonzero(ctx.field.points_are_clear(slots, clearance_m))
    return (float(s[clear[0]]), slots[clear[0]]) if len(clear) else None


def with_return(
    ctx: PlanningContext, name: str, switch: list[Phase], hold_from: float, trigger: float
) -> Candidate:
    """Complete a candidate with the earliest safe return to the nominal formation.

    Callers hold a topology at least until the place where the nominal formation broke (the
    violation it was chosen for), so that it is never left before the obstacle that needed it:
    without that hysteresis a switch made early came straight back and switched again. The
    return starts at the first point from ``hold_from`` on where the nominal formation is
    clear from there to the look-ahead beyond the end of the return (so that it is not left again
    at once) and the whole candidate, return included, rolls out safely.
    """
    config = ctx.config
    step = max(4 * config.sample_step_m, 1.0)
    ahead = int(np.ceil(config.look_ahead_m / config.sample_step_m))
    last_start = ctx.s_grid[-1] - (len(config.sysids) + 1) * config.transition_m
    returns = np.arange(max(hold_from, ctx.hold_until_m), last_start, step)
    # A return takes at least one transition, so this much must be clear whatever it is.
    first = np.searchsorted(ctx.s_grid, returns)
    least = np.searchsorted(ctx.s_grid, returns + config.transition_m + config.look_ahead_m)
    possible = nominal_clear_between(ctx, first, np.maximum(first + ahead, least) + 1)
    before_return = GrowingCheck(
        ctx, [*ctx.phases, *switch], grid_slice(ctx, trigger - config.sample_step_m, trigger)[0]
    )
    tries = np.flatnonzero(possible)
    for n, index in enumerate(tries):
        s_ret, k = returns[index], int(first[index])
        next_points = [float(p) for p in returns[tries[n + 1 : n + POINTS_AHEAD]]]
        hold = relative_path_frame(ctx, [*ctx.phases, *switch], float(s_ret), next_points)
        back = return_phases(ctx, hold, float(s_ret), name)
        if back is None:
            continue
        end = float(s_ret) + len(back) * config.transition_m
        if not np.all(ctx.nominal_clear[k : int(np.searchsorted(ctx.s_grid, end + config.look_ahead_m)) + 1]):
            continue  # the nominal formation would have to be left again right after the return
        phases = [*ctx.phases, *switch, *back]
        lo, hi = grid_slice(ctx, trigger - config.sample_step_m, end + config.sample_step_m)
        # The return moves nothing up to its first trigger: that part is the same for every return.
        cut = int(np.searchsorted(ctx.s_grid, min(p.trigger_s_m for p in back), "right"))
        reusable = cut - lo >= 2 and cut < hi
        if reusable and before_return.measured:
            tail = check_positions(
                rollout_window(ctx, phases, cut - 1, hi),
                ctx.s_grid[cut - 1 : hi],
                ctx.field,
                first_point=False,
                cap_m=ctx.cap_m,
            )
            check = continue_check(before_return.until(cut), tail, cut - 1 - lo)
        else:
            check = check_window(ctx, phases, lo, hi)
            if reusable:
                before_return.seed(check, cut - lo)
        violation = check.first_violation(
            config.sysids,
            config.clearance_m,
            config.min_separation_m,
            trigger,
            moving_separation_m=config.moving_separation_m,
        )
        if violation is None:
            return Candidate(name=name, phases=(*switch, *back), window_end_m=end, check=check, check_from=lo)
        if violation.s_m < s_ret:
            raise InfeasibleError(
                f"the {name} formation is not safe either: {describe_violation(ctx, violation)}"
            )
    raise InfeasibleError(
        f"the swarm cannot return from the {name} formation to {config.nominal_name} before the end"
    )


def return_phases(ctx: PlanningContext, hold: np.ndarray, s_ret: float, name: str) -> list[Phase] | None:
    """Staged phases from where the vehicles are (``hold``, path frame) to the nominal formation."""
    config = ctx.config
    heading = float(ctx.path.heading(min(s_ret, ctx.path.length_m)))
    nominal = np.asarray(config.nominal_offsets_m, dtype=float)
    nominal_pf = nominal if config.rotate_with_heading else nominal @ rotation(heading)
    leader = config.sysids.index(config.leader)
    slot_of = assign_slots(hold, nominal_pf, leader, leader_slot=leader)
    stages = stage_transition(hold, nominal_pf[slot_of], config.min_separation_m, config.moving_separation_m)
    if stages is None:
        return None
    cause = f"look-ahead of {config.look_ahead_m:g} m clear: back from {name} to {config.nominal_name}"
    edges = nominal_edges(config, slot_of)
    everyone = [leader] + [v for v in range(len(config.sysids)) if v != leader]
    phases = [
        make_phase(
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
    s_nominal = s_ret + (len(stages) - 1) * config.transition_m
    phases.append(
        nominal_phase(config, ctx.path, s_nominal, slot_of, cause, altitude_m=altitude_at(ctx, s_nominal))
    )
    return phases
