"""Kinematic rollout of a plan and its safety check: where every vehicle is, and how close it comes.

The rollout applies the execution model written in :mod:`gcs.core.plan` (ideal tracking of each
phase's references, straight-line transitions with a common eased progress over ``transition_m``)
on a grid of swarm-leader arc lengths, so that the planner and the tests judge a plan by the motion it
commands rather than by its slot tables. The check is exact for obstacles along each vehicle's
polyline between grid points, and samples vehicle–vehicle distances at the grid points.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gcs.core.obstacle_field import FloatArray, ObstacleField
from gcs.core.plan import OffsetFrame, Phase, Plan, transition_progress
from gcs.core.polyline import Polyline
from gcs.core.topology_switch import vehicle_pairs
from protocols.geometry import lengths


@dataclass(frozen=True)
class _Team:
    """One team of a phase, laid out for rollouts: its path and its members' columns and offsets."""

    path: Polyline
    own_path: bool  # flown from the phase's trigger (a team not led by the swarm leader)
    frame: OffsetFrame
    columns: np.ndarray  # (k,) vehicle columns of the rollout
    x_m: FloatArray  # (k,) the members' offsets
    y_m: FloatArray


class Roller:
    """Rolls phases out along one leader path; lays each phase out (team paths, columns) only once.

    The planner rolls the same phases out many times (every candidate repeats the plan so far),
    so it keeps one roller per mission; :func:`phase_positions` and :func:`rollout` make a
    throw-away one.
    """

    def __init__(
        self, sysids: tuple[int, ...], leader: int, transition_m: float, leader_path: Polyline
    ) -> None:
        self.sysids = sysids
        self.leader = leader
        self.transition_m = transition_m
        self.leader_path = leader_path
        self._column = {sysid: k for k, sysid in enumerate(sysids)}
        self._layouts: dict[int, tuple[Phase, tuple[_Team, ...]]] = {}  # id(phase) -> layout

    @classmethod
    def of(cls, plan: Plan) -> Roller:
        """A roller for ``plan``'s leader path and vehicles."""
        path = Polyline.through(np.asarray(plan.leader_path_enu_m)[:, :2])
        return cls(plan.sysids, plan.leader, plan.transition_m, path)

    def _layout(self, phase: Phase) -> tuple[_Team, ...]:
        memo = self._layouts.get(id(phase))
        if memo is None or memo[0] is not phase:
            teams = []
            for team, head in phase.leader_of_team.items():
                own = head != self.leader
                members = [sysid for sysid, member_team in phase.team_of.items() if member_team == team]
                teams.append(
                    _Team(
                        path=Polyline.through(np.asarray(phase.team_waypoints_enu_m[team])[:, :2])
                        if own
                        else self.leader_path,
                        own_path=own,
                        frame=phase.offsets_frame[team],
                        columns=np.array([self._column[sysid] for sysid in members], dtype=np.intp),
                        x_m=np.array([float(phase.offsets_m[sysid][0]) for sysid in members]),
                        y_m=np.array([float(phase.offsets_m[sysid][1]) for sysid in members]),
                    )
                )
            memo = (phase, tuple(teams))  # the phase is kept alive, so its id is not reused
            self._layouts[id(phase)] = memo
        return memo[1]

    def phase_positions(self, phase: Phase, s_m: FloatArray) -> FloatArray:
        """Where ``phase`` alone would put every vehicle at swarm-leader arc lengths ``s_m``, (T, N, 2).

        Meaningful for ``s_m ≥ phase.trigger_s_m``; a team path is flown from the trigger onwards.
        """
        out = np.zeros((len(s_m), len(self.sysids), 2))
        for team in self._layout(phase):
            path = team.path
            along = s_m - phase.trigger_s_m if team.own_path else s_m
            # All members at once: (T, k) arrays, elementwise the same arithmetic as one by one.
            x, y = team.x_m, team.y_m
            if team.frame == "trail":
                out[:, team.columns] = path.at_extended(np.minimum(along, path.length_m)[:, None] + x)
                continue
            if team.frame == "path":
                head_pos, heading = path.at_and_heading(along)
                c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
                out[:, team.columns, 0] = head_pos[:, 0:1] + (c * x - s * y)
                out[:, team.columns, 1] = head_pos[:, 1:2] + (s * x + c * y)
            else:
                head_pos = path.at(along)
                out[:, team.columns, 0] = head_pos[:, 0:1] + x
                out[:, team.columns, 1] = head_pos[:, 1:2] + y
        return out

    def blend(self, positions: FloatArray, phases: Sequence[Phase], s_m: FloatArray) -> FloatArray:
        """``positions`` (T, N, 2) at ``s_m`` with each of ``phases`` blended in over its transition.

        Up to its trigger a phase's progress is 0 and it moves nothing, so it is laid out only
        at the later samples (``s_m`` increases); ``positions`` itself is not changed.
        """
        out = positions
        for phase in phases:
            start = int(np.searchsorted(s_m, phase.trigger_s_m, "right"))
            if start == len(s_m):  # not started anywhere
                continue
            if out is positions:
                out = positions.copy()
            later = s_m[start:]
            progress = transition_progress(later - phase.trigger_s_m, self.transition_m)[:, None, None]
            out[start:] += progress * (self.phase_positions(phase, later) - out[start:])
        return out

    def rollout(self, phases: Sequence[Phase], s_m: FloatArray) -> FloatArray:
        """Every vehicle's position under ``phases`` at arc lengths ``s_m`` (increasing), (T, N, 2)."""
        return self.blend(self.phase_positions(phases[0], s_m), phases[1:], s_m)


def phase_positions(plan: Plan, phase: Phase, s_m: FloatArray) -> FloatArray:
    """Where ``phase`` alone would put every vehicle at swarm-leader arc lengths ``s_m``, (T, N, 2).

    Meaningful for ``s_m ≥ phase.trigger_s_m``; a team path is flown from the trigger onwards.
    """
    return Roller.of(plan).phase_positions(phase, s_m)


def rollout(plan: Plan, s_m: FloatArray) -> FloatArray:
    """Every vehicle's planned position at swarm-leader arc lengths ``s_m`` (increasing), (T, N, 2)."""
    return Roller.of(plan).rollout(plan.phases, s_m)


@dataclass(frozen=True)
class Violation:
    """The first place where a plan breaks a safety rule.

    Attributes:
        s_m: swarm-leader arc length where it happens, metres.
        what: "clearance" (a vehicle too close to an obstacle) or "separation" (two vehicles).
        sysids: the vehicle, or the two vehicles.
        obstacle: index of the mission obstacle (clearance only; −1 otherwise, or ≥ the number of
            mission obstacles for a virtual obstacle).
        value_m: the clearance or distance found, metres.
        position_m: where the (first) vehicle is then, ENU metres.
    """

    s_m: float
    what: str
    sysids: tuple[int, ...]
    obstacle: int
    value_m: float
    position_m: tuple[float, float]


@dataclass(frozen=True, eq=False)
class RolloutCheck:
    """A rollout with its least clearance and separation per sample.

    Attributes:
        s_m: (T,) swarm-leader arc lengths.
        positions_m: (T, N, 2) vehicle positions.
        clearance_m: (T - 1, N) least obstacle clearance on each vehicle's move between samples
            (at most the cap it was measured with, see :func:`check_positions`).
        clearance_source: (T - 1, N) obstacle index of that clearance (−1: none within the cap).
        separation_m: (T,) least vehicle–vehicle distance at each sample.
        moving_separation_m: (T - 1,) least distance, at either end of each move between samples,
            of the pairs whose relative position changes over it (a transition, a file turning a
            corner, a formation turning with its path): those are flown less exactly than a rigid
            formation, so the planner holds them to the separation plus an allowance (+inf: none).
    """

    s_m: FloatArray
    positions_m: FloatArray
    clearance_m: FloatArray
    clearance_source: np.ndarray
    separation_m: FloatArray
    moving_separation_m: FloatArray

    def distance_flown_m(self) -> float:
        """Total distance flown by all vehicles over the rollout, metres."""
        return float(np.sum(lengths(np.diff(self.positions_m, axis=0))))

    def first_violation(
        self,
        sysids: tuple[int, ...],
        clearance_m: float,
        separation_m: float,
        from_s_m: float = -np.inf,
        *,
        moving_separation_m: float | None = None,
    ) -> Violation | None:
        """The earliest sample at or after ``from_s_m`` breaking either rule, or None.

        ``moving_separation_m`` (default ``separation_m``) is what pairs whose relative position
        changes must keep; a move breaking it counts at its end sample.
        """
        bad_clear = np.flatnonzero(
            np.any(self.clearance_m < clearance_m - 1e-9, axis=1) & (self.s_m[1:] >= from_s_m)
        )
        bad_sep = self.separation_m < separation_m - 1e-9
        if moving_separation_m is not None and len(self.moving_separation_m):
            bad_sep = bad_sep.copy()
            bad_sep[1:] |= self.moving_separation_m < moving_separation_m - 1e-9
        bad_sep = np.flatnonzero(bad_sep & (self.s_m >= from_s_m))
        first_clear = bad_clear[0] if len(bad_clear) else None
        first_sep = bad_sep[0] if len(bad_sep) else None
        if first_clear is None and first_sep is None:
            return None
        if first_sep is None or (first_clear is not None and first_clear + 1 <= first_sep):
            t = int(first_clear)
            vehicle = int(np.argmin(self.clearance_m[t]))
            return Violation(
                s_m=float(self.s_m[t + 1]),
                what="clearance",
                sysids=(sysids[vehicle],),
                obstacle=int(self.clearance_source[t, vehicle]),
                value_m=float(self.clearance_m[t, vehicle]),
                position_m=tuple(self.positions_m[t + 1, vehicle]),
            )
        t = int(first_sep)
        a, b = _closest_pair(self.positions_m[t])
        value = float(np.linalg.norm(self.positions_m[t, a] - self.positions_m[t, b]))
        return Violation(
            s_m=float(self.s_m[t]),
            what="separation",
            sysids=(sysids[a], sysids[b]),
            obstacle=-1,
            value_m=value,
            position_m=tuple(self.positions_m[t, a]),
        )


def _closest_pair(points: FloatArray) -> tuple[int, int]:
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    d[np.diag_indices(len(points))] = np.inf
    a, b = np.unravel_index(np.argmin(d), d.shape)
    return int(a), int(b)


def check_plan(plan: Plan, field: ObstacleField, s_m: FloatArray) -> RolloutCheck:
    """Roll ``plan`` out on ``s_m`` and measure clearance and separation along it."""
    return check_positions(rollout(plan, s_m), s_m, field)


def check_positions(
    positions: FloatArray,
    s_m: FloatArray,
    field: ObstacleField,
    *,
    first_point: bool = True,
    cap_m: float = np.inf,
) -> RolloutCheck:
    """Measure clearance and separation along a rollout ``positions`` (T, N, 2) at ``s_m`` (T,).

    With ``first_point`` the first sample's own clearance (a polygon's inside test) is folded
    into the first move's; without it the moves alone are measured, so that a check can be
    continued from a sample of an earlier one. Clearances of ``cap_m`` or more are reported as
    ``cap_m`` (see :meth:`ObstacleField.segment_clearance_and_source`).
    """
    count = positions.shape[1]
    a = positions[:-1].reshape(-1, 2)
    b = positions[1:].reshape(-1, 2)
    clearance, source = field.segment_clearance_and_source(a, b, cap_m)
    clearance = clearance.reshape(-1, count)
    source = source.reshape(-1, count)
    if first_point and len(clearance):
        start_clear, start_source = field.point_clearance_and_source(positions[0])
        start_source = np.where(start_clear >= cap_m, -1, start_source)
        start_clear = np.minimum(start_clear, cap_m)
        # A polygon wholly containing a move is caught by the end point's inside test.
        clearance[0] = np.minimum(clearance[0], start_clear)
        source[0] = np.where(start_clear < clearance[0] + 1e-12, start_source, source[0])
    separation = np.full(len(s_m), np.inf)
    moving = np.full(max(len(s_m) - 1, 0), np.inf)
    x, y = positions[..., 0], positions[..., 1]
    pairs_i, pairs_j = vehicle_pairs(count)
    block = max(1, _PAIR_BLOCK // max(len(s_m), 1))
    for first in range(0, len(pairs_i), block):  # a block of pairs at once: (T, pairs) arrays
        i, j = pairs_i[first : first + block], pairs_j[first : first + block]
        dx, dy = x[:, i] - x[:, j], y[:, i] - y[:, j]
        squared = dx * dx + dy * dy
        separation = np.minimum(separation, squared.min(axis=1))
        ddx, ddy = dx[1:] - dx[:-1], dy[1:] - dy[:-1]
        moved = ddx * ddx + ddy * ddy > _RIGID_M**2
        moving = np.minimum(
            moving, np.where(moved, np.minimum(squared[:-1], squared[1:]), np.inf).min(axis=1)
        )
    # The least squared distance, then its root: the same as the least norm, bit for bit.
    separation = np.sqrt(separation)
    return RolloutCheck(
        s_m=s_m,
        positions_m=positions,
        clearance_m=clearance,
        clearance_source=source,
        separation_m=separation,
        moving_separation_m=np.sqrt(moving),
    )


_RIGID_M = 1e-6
"""A pair whose relative position changes less than this over a move between samples is rigid there."""

_PAIR_BLOCK = 1 << 18
"""Samples × pairs measured in one block (2 MB a float array). Pair by pair, a 16-vehicle rollout's
120 pairs cost 120 rounds of small numpy calls, 28 % of a ``check`` that planned 913 rollouts; a
128-vehicle swarm's 8,128 pairs at once would need gigabytes. The least of exact values is the same
in any grouping, so the figures are the same bit for bit."""
