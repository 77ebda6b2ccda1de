"""Formation slots for topology switching, slot assignment and safe transitions between slot sets.

Pure geometry on formation offsets (metres, relative to the swarm's leader): the slot sets of the
avoidance topologies (a single file), the
assignment of vehicles to slots without crossings, the staging of a transition so that the
minimum separation holds while vehicles move, and the consensus edges of a file.

Transitions are modelled as every moving vehicle travelling the straight line from its old slot to
its new one with a common progress τ ∈ [0, 1] in the leader's frame, which is how the formation
controller converges when all vehicles share its gains. Under that model the least distance
between two vehicles is exact (the distance from the origin to a segment of relative positions).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from itertools import combinations, pairwise

import numpy as np
from scipy.optimize import linear_sum_assignment

from gcs.core.obstacle_field import FloatArray
from protocols.geometry import point_segment_distance, point_segment_distance_pairs


def rotation(heading_rad: float) -> FloatArray:
    """2×2 rotation from the path frame (x along the heading, y to its left) to ENU."""
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return np.array([[c, -s], [s, c]])


def line_slots(count: int, spacing_m: float) -> FloatArray:
    """Single file behind the leader in the path frame: slot k at (−k·spacing, 0); slot 0 is the leader's."""
    return np.column_stack([-spacing_m * np.arange(count), np.zeros(count)])


def assign_slots(current_m: FloatArray, slots_m: FloatArray, leader: int, leader_slot: int = 0) -> np.ndarray:
    """Give every vehicle a slot, least total squared distance, the leader keeping ``leader_slot``.

    Minimising the sum of squared distances makes the straight-line moves free of crossings
    (two crossing moves could be swapped for a smaller sum).

    Args:
        current_m: (N, 2) current offsets of the vehicles (row = vehicle index).
        slots_m: (N, 2) slot offsets.
        leader: index of the leader vehicle.
        leader_slot: index of the leader's slot (its offset is the origin of the others).

    Returns:
        (N,) slot index per vehicle.
    """
    count = len(current_m)
    others = [i for i in range(count) if i != leader]
    free = [k for k in range(count) if k != leader_slot]
    squared = (current_m[others, None, :] - slots_m[None, free, :]) ** 2
    cost = squared[..., 0] + squared[..., 1]  # (a sum over the last axis, without a reduction)
    rows, cols = linear_sum_assignment(cost)
    slot_of = np.full(count, leader_slot, dtype=int)
    slot_of[np.asarray(others, dtype=int)[rows]] = np.asarray(free, dtype=int)[cols]
    return slot_of


def transition_min_distance(old_m: FloatArray, new_m: FloatArray) -> float:
    """Least vehicle–vehicle distance while all vehicles move old → new with a common progress."""
    count = len(old_m)
    if count < 2:
        return np.inf
    i, j = vehicle_pairs(count)
    return float(np.min(point_segment_distance(_ORIGIN, old_m[i] - old_m[j], new_m[i] - new_m[j])))


_ORIGIN = np.zeros((1, 2))
_ORIGIN.setflags(write=False)


@cache
def vehicle_pairs(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Every vehicle pair (i < j) of ``count`` vehicles, as two index arrays (computed once per count)."""
    return np.triu_indices(count, k=1)


def stage_transition(
    old_m: FloatArray, new_m: FloatArray, min_separation_m: float, moving_separation_m: float | None = None
) -> list[FloatArray] | None:
    """Split a transition into stages that each keep the minimum separation.

    The first choice is one simultaneous move. When that brings two vehicles too close, the
    largest group that can move together (others holding their slots) moves first, and so on; of
    groups of one size, the first in the order of ``itertools.combinations`` over the vehicles
    still to move (:func:`_first_group`).

    Args:
        old_m: (N, 2) offsets before.
        new_m: (N, 2) offsets after.
        min_separation_m: least vehicle–vehicle distance allowed at any moment.
        moving_separation_m: least distance of a pair of which a vehicle moves in a stage (the
            planner's separation allowance on top; default ``min_separation_m``); a pair that
            holds its slots keeps what it has.

    Returns:
        The slot sets after each stage (the last one is ``new_m``), or None when no order of
        straight moves keeps the separation (for example, a target slot already too close).
    """
    current = np.array(old_m, dtype=float)
    stages: list[FloatArray] = []
    # np.isclose's test (finite offsets), without its overhead.
    close = np.abs(current - new_m) <= 1e-8 + 1e-5 * np.abs(new_m)
    moving = [int(i) for i in np.flatnonzero(~(close[:, 0] & close[:, 1]))]
    while moving:
        chosen = _first_group(_PairRules.of(current, new_m, min_separation_m, moving_separation_m), moving)
        if chosen is None:
            return None
        current = current.copy()
        current[list(chosen)] = new_m[list(chosen)]
        stages.append(current)
        moving = [i for i in moving if i not in chosen]
    return stages


class _PairRules:
    """Which pairs keep the separation in a stage, by what each of the two does (moves or holds).

    A pair's least distance in a stage depends only on whether each of its two vehicles moves
    (straight from its current offset to its new one, common progress) or holds its current
    offset, so the four cases are computed once per stage for every pair, with the very
    arithmetic a whole stage's check uses (``point_segment_distance`` on the pairs' relative
    offsets), instead of once per candidate group: a 16-vehicle split's return made 952,453 such
    checks of every pair for one ``check`` (214 of its 244 s).

    Attributes:
        both: (N, N) pair ok when both move.
        first: (N, N) ``[a, b]`` ok when a moves and b holds.
        neither: (N, N) ok when both hold.
    """

    def __init__(self, both: np.ndarray, first: np.ndarray, neither: np.ndarray) -> None:
        self.both, self.first, self.neither = both.tolist(), first.tolist(), neither.tolist()

    @classmethod
    def of(
        cls, current: FloatArray, new: FloatArray, min_separation_m: float, moving_separation_m: float | None
    ) -> _PairRules:
        count = len(current)
        moving_need = (
            min_separation_m
            if moving_separation_m is None or moving_separation_m <= min_separation_m
            else moving_separation_m
        )
        i, j = vehicle_pairs(count)
        start = current[i] - current[j]

        def keeps(end: FloatArray, need: float) -> np.ndarray:
            table = np.zeros((count, count), dtype=bool)
            table[i, j] = point_segment_distance_pairs(np.zeros_like(start), start, end) >= need
            return table

        both = keeps(new[i] - new[j], moving_need)
        first = keeps(new[i] - current[j], moving_need)
        second = keeps(current[i] - new[j], moving_need)
        neither = keeps(start, min_separation_m)
        return cls(both | both.T, first | second.T, neither | neither.T)

    def ok(self, a: int, a_moves: bool, b: int, b_moves: bool) -> bool:
        """Whether vehicles a and b keep their separation when each moves or holds as given."""
        if a_moves:
            return self.both[a][b] if b_moves else self.first[a][b]
        return self.first[b][a] if b_moves else self.neither[a][b]


def _first_group(rules: _PairRules, moving: list[int]) -> tuple[int, ...] | None:
    """The largest group of ``moving`` that can move together while the rest hold, the first of its
    size in ``itertools.combinations(moving, size)`` order; None when not even one can move.

    A depth-first search over ``moving`` in order, each vehicle taken (moving) before it is left
    (holding), visits groups of one size in exactly the order of ``combinations``, and drops a
    branch as soon as one pair decided in it breaks the separation: no group below it could keep
    it, so the first group found is the first that the whole enumeration would find. Vehicles not
    in ``moving`` hold throughout.
    """
    moving_set = set(moving)
    holding = [v for v in range(len(rules.neither)) if v not in moving_set]
    if not all(rules.ok(a, False, b, False) for a, b in combinations(holding, 2)):
        return None
    can = {
        (v, moves): all(rules.ok(v, moves, h, False) for h in holding)
        for v in moving
        for moves in (True, False)
    }
    decided: list[tuple[int, bool]] = []

    def search(position: int, size: int, taken: int) -> bool:
        if position == len(moving):
            return taken == size
        vehicle = moving[position]
        for moves in (True, False):
            if (moves and taken == size) or (not moves and len(moving) - position - 1 < size - taken):
                continue
            if not can[vehicle, moves] or not all(rules.ok(u, m, vehicle, moves) for u, m in decided):
                continue
            decided.append((vehicle, moves))
            if search(position + 1, size, taken + moves):
                return True
            decided.pop()
        return False

    for size in range(len(moving), 0, -1):
        if search(0, size, 0):
            return tuple(v for v, moves in decided if moves)
    return None


def file_edges(order: Sequence[int]) -> list[tuple[int, int]]:
    """Consensus edges of a single file: each vehicle with the one ahead of it and with the file's
    head (``order`` = head first).

    A chain alone makes each vehicle track the one ahead, and the lags add up along it: in a
    16-vehicle split each team's file of eight trailed its leader round an obstacle with the
    errors growing by about 0.1 m per hop, 0.5-1.1 m at the tail, and flew 0.3 m closer to the
    obstacle than planned. With the head as a neighbour every member is one hop from it.
    """
    chain = [(min(a, b), max(a, b)) for a, b in pairwise(order)]
    head = order[0] if len(order) else None
    to_head = [(min(head, v), max(head, v)) for v in order[2:]] if head is not None else []
    return sorted(set(chain + to_head))
