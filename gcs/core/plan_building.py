"""Building blocks shared by the planner's steps: its working state, phases and plan views.

The planner (:mod:`gcs.core.planner`) and its candidate topologies
(:mod:`gcs.core.switch_candidates`) build phases, plans and rollouts the same way; this module is
that common ground, so that neither copies the other.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.core.obstacle_field import FloatArray, ObstacleField
from gcs.core.plan import OffsetFrame, Phase, Plan, Vec3
from gcs.core.plan_check import Roller, RolloutCheck, Violation, check_positions
from gcs.core.planner_config import PlannerConfig
from gcs.core.polyline import Polyline
from gcs.core.topology_switch import rotation, stage_transition
from protocols.graph import check_leader_paths

# Paths are planned this much wider than the clearance, so that the safety check, which samples
# them by arc length and so cuts their corners by a few millimetres, finds them clear.
PLANNING_ALLOWANCE_M = 0.05
_FIRST_CHUNK = 256  # samples measured ahead first when looking for a plan's next violation
POINTS_AHEAD = 16  # single points of the committed rollout computed together (see rollout_point)
# Plan checks compare clearances with the clearance only; beyond this much more they are not measured.
CHECK_CAP_ABOVE_M = 1.0


class InfeasibleError(Exception):
    """Raised inside the planner when no plan exists; turned into a PlanResult."""


@dataclass
class PlanningContext:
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
    committed: tuple[tuple[Phase, ...], FloatArray] | None = None  # rollout of ``phases`` on s_grid
    committed_check: tuple[tuple[Phase, ...], RolloutCheck] | None = None  # its check
    committed_points: tuple[tuple[Phase, ...], dict[float, FloatArray]] | None = None  # at single points
    unclear_count: tuple[np.ndarray, np.ndarray] | None = None  # (nominal_clear, running count of False)
    leader_paths_ok: dict[tuple[int, tuple[tuple[int, int], ...]], bool] = field(default_factory=dict)
    roller: Roller = field(init=False)
    leader_path_enu_m: tuple[Vec3, ...] = field(init=False)

    @property
    def cap_m(self) -> float:
        """Clearance above which plan checks need no exact value (see ``check_positions``), metres."""
        return self.config.clearance_m + CHECK_CAP_ABOVE_M

    def __post_init__(self) -> None:
        self.leader_path_enu_m = lift(self.path.points_m, self.config.altitude_m)
        self.roller = Roller(self.config.sysids, self.config.leader, self.config.transition_m, self.path)


def grid(s_from: float, s_to: float, step: float) -> FloatArray:
    return np.linspace(s_from, s_to, max(2, int(np.ceil((s_to - s_from) / step)) + 1))


def plan_of(ctx: PlanningContext, phases: Sequence[Phase], cost: float = 0.0) -> Plan:
    config = ctx.config
    return Plan(
        sysids=config.sysids,
        leader=config.leader,
        altitude_m=config.altitude_m,
        cruise_speed_mps=config.cruise_speed_mps,
        transition_m=config.transition_m,
        leader_path_enu_m=ctx.leader_path_enu_m,
        phases=tuple(phases),
        cost_m=cost,
    )


def lift(points_xy: FloatArray, altitude_m: float) -> tuple[Vec3, ...]:
    return tuple((float(x), float(y), float(altitude_m)) for x, y in points_xy)


def nominal_frame(config: PlannerConfig) -> OffsetFrame:
    return "path" if config.rotate_with_heading else "enu"


def nominal_edges(config: PlannerConfig, slot_of: np.ndarray) -> tuple[tuple[int, int], ...]:
    """The nominal edges, carried over to the vehicles now holding each nominal slot."""
    sysids = config.sysids
    vehicle_at_slot = {int(slot): sysids[v] for v, slot in enumerate(slot_of)}
    if config.nominal_edges is None:
        leader_slot = sysids.index(config.leader)
        pairs = [(leader_slot, k) for k in range(len(sysids)) if k != leader_slot]
    else:
        pairs = [(sysids.index(a), sysids.index(b)) for a, b in config.nominal_edges]
    return tuple(sorted({undirected_edge(vehicle_at_slot[a], vehicle_at_slot[b]) for a, b in pairs}))


def undirected_edge(a: int, b: int) -> tuple[int, int]:
    return (a, b) if a < b else (b, a)


def make_phase(
    ctx: PlanningContext,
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
    edge_tuple = tuple(sorted({undirected_edge(a, b) for a, b in edges}))
    local = {sysids[v]: k for members in teams for k, v in enumerate(members)}
    for t, members in enumerate(teams):
        member_ids = {sysids[v] for v in members}
        inner = [(local[a], local[b]) for a, b in edge_tuple if a in member_ids and b in member_ids]
        topology = (len(members), tuple(inner))
        if topology not in ctx.leader_paths_ok:  # the same few topologies recur in every candidate
            ctx.leader_paths_ok[topology] = check_leader_paths(len(members), inner, [0]).ok
        if not ctx.leader_paths_ok[topology]:
            raise InfeasibleError(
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
        team_waypoints_enu_m={t: lift(w, config.altitude_m) for t, w in (team_waypoints or {}).items()},
        cause=cause,
    )


def nominal_phase(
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
        offsets_frame={0: nominal_frame(config)},
        edges=nominal_edges(config, slot_of),
        team_waypoints_enu_m={},
        cause=cause,
    )


def offsets_in_path_frame(ctx: PlanningContext, phase: Phase, s_m: float) -> np.ndarray:
    """A single-team phase's offsets (N, 2) expressed in the leader's path frame at ``s_m``."""
    offsets = np.array([phase.offsets_m[sysid][:2] for sysid in ctx.config.sysids], dtype=float)
    if phase.offsets_frame[0] == "path":
        return offsets
    return offsets @ rotation(float(ctx.path.heading(s_m)))


def staged_phases(
    ctx: PlanningContext,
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
        raise InfeasibleError(
            f"no order of straight moves reaches the {name} slots keeping the minimum separation"
        )
    phases = []
    for k, offsets in enumerate(stages):
        last = k == len(stages) - 1
        label = name if last else f"{name} stage {k + 1}/{len(stages)}"
        phases.append(make_phase(label, s_from + k * ctx.config.transition_m, offsets, last))
    return phases


def describe_violation(ctx: PlanningContext, violation: Violation) -> str:
    x, y = violation.position_m
    if violation.what == "separation":
        a, b = violation.sysids
        return f"vehicles {a} and {b} would come {violation.value_m:.2f} m apart near ({x:.1f}, {y:.1f})"
    return (
        f"vehicle {violation.sysids[0]} would pass {violation.value_m:.2f} m from "
        f"{ctx.descriptions[violation.obstacle]} near ({x:.1f}, {y:.1f})"
    )


def nominal_clear_between(ctx: PlanningContext, start: ArrayLike, stop: ArrayLike) -> NDArray[np.bool_]:
    """Whether ``ctx.nominal_clear[start:stop]`` is all true, for each pair of sample indices.

    Slices as Python does (clamped to the grid; an empty slice is clear), from a running count of
    the unclear samples, so that many stretches are tested at once.
    """
    clear = ctx.nominal_clear
    if ctx.unclear_count is None or ctx.unclear_count[0] is not clear:
        ctx.unclear_count = (clear, np.concatenate([[0], np.cumsum(~clear)]))
    count = ctx.unclear_count[1]
    size = len(clear)
    lo = np.clip(np.asarray(start), 0, size)
    hi = np.clip(np.asarray(stop), 0, size)
    return (hi <= lo) | (count[hi] == count[np.minimum(lo, hi)])


def blocked_end(ctx: PlanningContext, s_m: float) -> float:
    """End of the stretch from ``s_m`` on where the nominal formation is not clear over the look-ahead."""
    ahead = int(np.ceil(ctx.config.look_ahead_m / ctx.config.sample_step_m))
    k = np.arange(int(np.searchsorted(ctx.s_grid, s_m)), len(ctx.nominal_clear))
    clear = np.flatnonzero(nominal_clear_between(ctx, k, k + ahead + 1))
    return float(ctx.s_grid[k[clear[0]]]) if len(clear) else float(ctx.s_grid[-1])


def rollout_point(
    ctx: PlanningContext, phases: Sequence[Phase], s_m: float, ahead_m: Sequence[float] = ()
) -> FloatArray:
    """Every vehicle's position (N, 2) under ``phases`` (extending ``ctx.phases``) at arc length ``s_m``.

    The committed phases' part is kept per point: candidates that differ only after the
    committed phases (a split's station-keeping modes) ask for the same points. It is computed
    for ``ahead_m`` (points likely to be asked next) at the same time, in one vectorised
    rollout (elementwise, so each point's value is what it would be alone).
    """
    committed = tuple(ctx.phases)
    if len(phases) < len(committed) or any(a is not b for a, b in zip(phases, committed, strict=False)):
        raise ValueError("rollout_point: phases must extend the committed phases")
    memo = ctx.committed_points
    if (
        memo is None
        or len(memo[0]) != len(committed)
        or any(a is not b for a, b in zip(memo[0], committed, strict=True))
    ):
        memo = ctx.committed_points = (committed, {})
    at = np.array([s_m])
    base = memo[1].get(s_m)
    if base is None:
        points = np.array([s_m, *(p for p in ahead_m if p not in memo[1])])
        order = np.argsort(points, kind="stable")  # rollouts take increasing arc lengths
        positions = ctx.roller.rollout(committed, points[order])
        for k, row in zip(order, positions, strict=True):
            memo[1][points[k]] = row[None]
        base = memo[1][s_m]
    return ctx.roller.blend(base, phases[len(committed) :], at)[0]


def committed_rollout(ctx: PlanningContext) -> FloatArray:
    """The rollout of ``ctx.phases`` on the whole ``s_grid``, (T, N, 2), extended as phases are added."""
    phases = tuple(ctx.phases)
    cached = ctx.committed
    if (
        cached is not None
        and len(cached[0]) <= len(phases)
        and all(a is b for a, b in zip(cached[0], phases, strict=False))
    ):
        positions = ctx.roller.blend(cached[1], phases[len(cached[0]) :], ctx.s_grid)
    else:
        positions = ctx.roller.rollout(phases, ctx.s_grid)
    ctx.committed = (phases, positions)
    return positions


def rollout_window(ctx: PlanningContext, phases: Sequence[Phase], lo: int, hi: int) -> FloatArray:
    """The rollout of ``phases`` on ``s_grid[lo:hi]``; ``phases`` extends ``ctx.phases``, (hi - lo, N, 2).

    Blending is elementwise, so the committed rollout's rows are exactly those a full rollout gives.
    """
    count = len(ctx.phases)
    if not all(a is b for a, b in zip(phases[:count], ctx.phases, strict=True)):
        raise ValueError("rollout_window: phases must extend the committed phases")
    base = committed_rollout(ctx)[lo:hi]
    return ctx.roller.blend(base, phases[count:], ctx.s_grid[lo:hi])


def grid_slice(ctx: PlanningContext, s_from: float, s_to: float) -> tuple[int, int]:
    """Index range ``lo:hi`` of the grid samples with ``s_from <= s <= s_to``."""
    grid_m = ctx.s_grid
    return int(np.searchsorted(grid_m, s_from, "left")), int(np.searchsorted(grid_m, s_to, "right"))


def check_window(ctx: PlanningContext, phases: Sequence[Phase], lo: int, hi: int) -> RolloutCheck:
    """Clearance and separation of ``phases`` (extending ``ctx.phases``) on ``s_grid[lo:hi]``."""
    return check_positions(rollout_window(ctx, phases, lo, hi), ctx.s_grid[lo:hi], ctx.field, cap_m=ctx.cap_m)


def check_committed(ctx: PlanningContext, upto: int | None = None) -> RolloutCheck:
    """The check of ``ctx.phases`` on the grid's first ``upto`` samples (or more; all by default).

    Measured samples are kept: phases added or removed change the rollout only from their
    triggers on (before, their progress is 0), so only later samples are measured again, and
    only as far as asked.
    """
    phases = tuple(ctx.phases)
    count = len(ctx.s_grid)
    upto = count if upto is None else min(upto, count)
    last = ctx.committed_check
    valid = 0
    if last is not None:
        shared = 0
        while shared < min(len(last[0]), len(phases)) and last[0][shared] is phases[shared]:
            shared += 1
        changed = [*last[0][shared:], *phases[shared:]]
        valid = len(last[1].s_m)
        if changed:  # samples after the first changed trigger move
            valid = min(valid, int(np.searchsorted(ctx.s_grid, min(p.trigger_s_m for p in changed), "right")))
        if not changed and valid >= upto:
            return last[1]
    positions = committed_rollout(ctx)
    hi = max(upto, valid)
    if valid < 2 or last is None:
        check = check_positions(positions[:hi], ctx.s_grid[:hi], ctx.field, cap_m=ctx.cap_m)
    else:
        lo = valid - 1
        tail = check_positions(
            positions[lo:hi], ctx.s_grid[lo:hi], ctx.field, first_point=False, cap_m=ctx.cap_m
        )
        check = continue_check(last[1], tail, lo)
    ctx.committed_check = (phases, check)
    return check


def continue_check(head: RolloutCheck, tail: RolloutCheck, at: int) -> RolloutCheck:
    """``head``'s first ``at`` samples, then ``tail`` (checked with first_point=False from sample ``at``)."""
    return RolloutCheck(
        s_m=np.concatenate([head.s_m[:at], tail.s_m]),
        positions_m=np.concatenate([head.positions_m[:at], tail.positions_m]),
        clearance_m=np.concatenate([head.clearance_m[:at], tail.clearance_m]),
        clearance_source=np.concatenate([head.clearance_source[:at], tail.clearance_source]),
        separation_m=np.concatenate([head.separation_m[:at], tail.separation_m]),
    )


class GrowingCheck:
    """The check of fixed ``phases`` (extending ``ctx.phases``) on ``s_grid[lo:hi]`` for growing ``hi``.

    A candidate tries its return at later and later points; its phases before the return are the
    same each time, so their check is measured once per sample and grown as needed.
    """

    def __init__(self, ctx: PlanningContext, phases: Sequence[Phase], lo: int) -> None:
        self._ctx = ctx
        self._phases = tuple(phases)
        self._lo = lo
        self._check: RolloutCheck | None = None

    def until(self, hi: int) -> RolloutCheck:
        """The check on ``s_grid[lo:hi]``."""
        ctx, lo = self._ctx, self._lo
        have = 0 if self._check is None else len(self._check.s_m)
        if have < hi - lo:
            start = lo if self._check is None else lo + have - 1
            part = check_positions(
                rollout_window(ctx, self._phases, start, hi),
                ctx.s_grid[start:hi],
                ctx.field,
                first_point=self._check is None,
                cap_m=ctx.cap_m,
            )
            self._check = part if self._check is None else continue_check(self._check, part, have - 1)
        assert self._check is not None
        return _first_samples(self._check, hi - lo)

    @property
    def measured(self) -> int:
        """How many samples (from ``lo``) are measured."""
        return 0 if self._check is None else len(self._check.s_m)

    def seed(self, check: RolloutCheck, samples: int) -> None:
        """Take the first ``samples`` of ``check``, a check from ``lo`` of phases that agree with
        these there (the same phases and more, whose first trigger is at or after those samples)."""
        self._check = _first_samples(check, samples)


def _first_samples(check: RolloutCheck, samples: int) -> RolloutCheck:
    return RolloutCheck(
        s_m=check.s_m[:samples],
        positions_m=check.positions_m[:samples],
        clearance_m=check.clearance_m[: samples - 1],
        clearance_source=check.clearance_source[: samples - 1],
        separation_m=check.separation_m[:samples],
    )


def first_committed_violation(ctx: PlanningContext, from_s_m: float) -> Violation | None:
    """The first violation of ``ctx.phases`` at or after ``from_s_m``, measuring only as far as it.

    The check is extended in chunks that double, so a violation close ahead costs a short check.
    """
    config = ctx.config
    count = len(ctx.s_grid)
    upto = int(np.searchsorted(ctx.s_grid, from_s_m)) + _FIRST_CHUNK
    while True:
        check = check_committed(ctx, upto)
        violation = check.first_violation(
            config.sysids, config.clearance_m, config.min_separation_m, from_s_m
        )
        if violation is not None or len(check.s_m) >= count:
            return violation
        upto = 2 * len(check.s_m)


def relative_path_frame(
    ctx: PlanningContext, phases: Sequence[Phase], s_m: float, ahead_m: Sequence[float] = ()
) -> np.ndarray:
    """Where ``phases`` put every vehicle at ``s_m``, relative to the leader, in its path frame (N, 2).

    ``ahead_m``: points likely to be asked next (see :func:`rollout_point`).
    """
    at = rollout_point(ctx, phases, s_m, ahead_m)
    leader = ctx.config.sysids.index(ctx.config.leader)
    return (at - at[leader]) @ rotation(float(ctx.path.heading(min(s_m, ctx.path.length_m))))
