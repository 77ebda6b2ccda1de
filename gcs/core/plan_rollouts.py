"""Rollouts and checks of the plan being built, measured once and reused across candidates.

The planner rolls the same committed phases out for every candidate, at grid windows and at
single points, and checks the plan after every stretch; these functions keep what was measured
in the planning context (:class:`~gcs.core.plan_building.PlanningContext`) and measure only what
changed. Every reuse is exact: a phase moves nothing before its trigger, and rollouts and
checks are elementwise, so a kept value is bit for bit the one a fresh computation gives.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gcs.core.obstacle_field import FloatArray
from gcs.core.plan import Phase
from gcs.core.plan_building import PlanningContext
from gcs.core.plan_check import RolloutCheck, Violation, check_positions
from gcs.core.topology_switch import rotation

_FIRST_CHUNK = 256  # samples measured ahead first when looking for a plan's next violation
POINTS_AHEAD = 16  # single points of the committed rollout computed together (see rollout_point)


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
        valid, changed = _still_valid(ctx, last, phases)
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


def _still_valid(
    ctx: PlanningContext, last: tuple[tuple[Phase, ...], RolloutCheck], phases: tuple[Phase, ...]
) -> tuple[int, bool]:
    """How many samples of the check ``last`` (of its phases) hold for ``phases``, and whether they differ."""
    shared = 0
    while shared < min(len(last[0]), len(phases)) and last[0][shared] is phases[shared]:
        shared += 1
    changed = [*last[0][shared:], *phases[shared:]]
    valid = len(last[1].s_m)
    if changed:  # samples after the first changed trigger move
        valid = min(valid, int(np.searchsorted(ctx.s_grid, min(p.trigger_s_m for p in changed), "right")))
    return valid, bool(changed)


def adopt_check(ctx: PlanningContext, check: RolloutCheck, lo: int) -> None:
    """Keep ``check``, of ``ctx.phases`` on ``s_grid[lo:]`` (a candidate's, just committed), for
    :func:`check_committed`, so that its samples are not measured again.

    Its first move is not taken (it may fold in the first point's own clearance), so it is used
    only when the committed check is still valid up to the sample after ``lo``.
    """
    last = ctx.committed_check
    if last is None:
        return
    phases = tuple(ctx.phases)
    valid, _ = _still_valid(ctx, last, phases)
    at = valid - 1  # the sample from which the candidate's moves replace the old check's
    if at < lo + 1 or at >= lo + len(check.s_m) - 1:
        return
    ctx.committed_check = (phases, continue_check(last[1], _samples_from(check, at - lo), at))


def _samples_from(check: RolloutCheck, first: int) -> RolloutCheck:
    """``check`` from its sample ``first`` on (the moves from there: as if checked with first_point=False)."""
    return RolloutCheck(
        s_m=check.s_m[first:],
        positions_m=check.positions_m[first:],
        clearance_m=check.clearance_m[first:],
        clearance_source=check.clearance_source[first:],
        separation_m=check.separation_m[first:],
        moving_separation_m=check.moving_separation_m[first:],
    )


def continue_check(head: RolloutCheck, tail: RolloutCheck, at: int) -> RolloutCheck:
    """``head``'s first ``at`` samples, then ``tail`` (checked with first_point=False from sample ``at``)."""
    return RolloutCheck(
        s_m=np.concatenate([head.s_m[:at], tail.s_m]),
        positions_m=np.concatenate([head.positions_m[:at], tail.positions_m]),
        clearance_m=np.concatenate([head.clearance_m[:at], tail.clearance_m]),
        clearance_source=np.concatenate([head.clearance_source[:at], tail.clearance_source]),
        separation_m=np.concatenate([head.separation_m[:at], tail.separation_m]),
        moving_separation_m=np.concatenate([head.moving_separation_m[:at], tail.moving_separation_m]),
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
        moving_separation_m=check.moving_separation_m[: samples - 1],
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
            config.sysids,
            config.clearance_m,
            config.min_separation_m,
            from_s_m,
            moving_separation_m=config.moving_separation_m,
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
