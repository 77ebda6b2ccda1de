"""Building blocks shared by the planner's steps: its working state, phases and plan views.

The planner (:mod:`gcs.core.planner`) and its candidate topologies
(:mod:`gcs.core.switch_candidates`) build phases, plans and rollouts the same way; this module is
that common ground, so that neither copies the other.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.core.obstacle_field import FloatArray, ObstacleField
from gcs.core.plan import OffsetFrame, Phase, Plan, Vec3, path_altitude_m
from gcs.core.plan_check import Roller, RolloutCheck, Violation
from gcs.core.planner_config import PlannerConfig
from gcs.core.polyline import Polyline
from gcs.core.topology_switch import rotation, stage_transition
from protocols.graph import check_leader_paths

# Paths are planned this much wider than the clearance, so that the safety check, which samples
# them by arc length and so cuts their corners by a few millimetres, finds them clear.
PLANNING_ALLOWANCE_M = 0.05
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
    altitudes_m: FloatArray | None = None  # at each point of ``path`` (None: the config's altitude)
    roller: Roller = field(init=False)
    leader_path_enu_m: tuple[Vec3, ...] = field(init=False)

    @cached_property
    def path_samples(self) -> tuple[FloatArray, FloatArray]:
        """The grid samples on the leader's path (arc length at most its length) and its points there."""
        s = self.s_grid[self.s_grid <= self.path.length_m]
        return s, self.path.at(s)

    @property
    def cap_m(self) -> float:
        """Clearance above which plan checks need no exact value (see ``check_positions``), metres."""
        return self.config.clearance_m + CHECK_CAP_ABOVE_M

    def __post_init__(self) -> None:
        altitudes = self.config.altitude_m if self.altitudes_m is None else self.altitudes_m
        self.leader_path_enu_m = lift(self.path.points_m, altitudes)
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


def lift(points_xy: FloatArray, altitude_m: float | FloatArray) -> tuple[Vec3, ...]:
    """Points at one altitude, or each at its own."""
    z = np.broadcast_to(np.asarray(altitude_m, dtype=float), (len(points_xy),))
    return tuple((float(x), float(y), float(h)) for (x, y), h in zip(points_xy, z, strict=True))


def altitude_at(ctx: PlanningContext, s_m: float) -> float:
    """The swarm leader's planned altitude at arc length ``s_m`` of its path, metres."""
    return float(path_altitude_m(ctx.leader_path_enu_m, s_m))


def team_altitudes(ctx: PlanningContext, points_xy: FloatArray) -> FloatArray:
    """Altitudes for a team path beside the leader's: the leader path's at the nearest of its samples."""
    samples, on_path = ctx.path_samples
    nearest = np.argmin(np.linalg.norm(np.asarray(points_xy)[:, None, :] - on_path[None], axis=-1), axis=1)
    return path_altitude_m(ctx.leader_path_enu_m, samples[nearest])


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
        trigger_enu_m=(float(position[0]), float(position[1]), altitude_at(ctx, trigger_s_m)),
        team_of=team_of,
        leader_of_team=leader_of_team,
        offsets_m={sysids[v]: (float(x), float(y), 0.0) for v, (x, y) in enumerate(offsets)},
        offsets_frame=dict(enumerate([frame] * len(teams) if isinstance(frame, str) else frame)),
        edges=edge_tuple,
        team_waypoints_enu_m={t: lift(w, team_altitudes(ctx, w)) for t, w in (team_waypoints or {}).items()},
        cause=cause,
    )


def nominal_phase(
    config: PlannerConfig,
    path: Polyline,
    trigger_s_m: float,
    slot_of: np.ndarray,
    cause: str,
    *,
    altitude_m: float | None = None,
) -> Phase:
    """The nominal formation with vehicle ``v`` in nominal slot ``slot_of[v]``; ``altitude_m`` is the
    leader's where it triggers (default the path's start altitude)."""
    sysids = config.sysids
    offsets = np.asarray(config.nominal_offsets_m, dtype=float)[slot_of]
    position = path.at(min(trigger_s_m, path.length_m))
    return Phase(
        formation=config.nominal_name,
        trigger_s_m=float(trigger_s_m),
        trigger_enu_m=(
            float(position[0]),
            float(position[1]),
            float(config.altitude_m if altitude_m is None else altitude_m),
        ),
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
    stages = stage_transition(current, target, ctx.config.min_separation_m, ctx.config.moving_separation_m)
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
    lo = np.minimum(np.maximum(start, 0), size)
    hi = np.minimum(np.maximum(stop, 0), size)
    return (hi <= lo) | (count[hi] == count[np.minimum(lo, hi)])


def blocked_end(ctx: PlanningContext, s_m: float) -> float:
    """End of the stretch from ``s_m`` on where the nominal formation is not clear over the look-ahead."""
    ahead = int(np.ceil(ctx.config.look_ahead_m / ctx.config.sample_step_m))
    k = np.arange(int(np.searchsorted(ctx.s_grid, s_m)), len(ctx.nominal_clear))
    clear = np.flatnonzero(nominal_clear_between(ctx, k, k + ahead + 1))
    return float(ctx.s_grid[k[clear[0]]]) if len(clear) else float(ctx.s_grid[-1])
