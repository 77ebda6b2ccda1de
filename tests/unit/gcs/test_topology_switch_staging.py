"""The staged transition's group search against the enumeration it replaced, stage for stage.

``stage_transition`` used to try every group of the vehicles still to move, largest first, in
``itertools.combinations`` order, checking every pair of the swarm for each; the search now decides
pairs once per stage and prunes. The enumeration is kept here as the reference: both must give the
same stages (bit for bit) or both refuse.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.topology_switch import stage_transition, transition_min_distance, vehicle_pairs
from protocols.geometry import point_segment_distance

_ORIGIN = np.zeros((1, 2))


def _keeps(
    old: np.ndarray, new: np.ndarray, group: tuple[int, ...], minimum: float, moving: float | None
) -> bool:
    if moving is None or moving <= minimum:
        return transition_min_distance(old, new) >= minimum
    i, j = vehicle_pairs(len(old))
    distance = point_segment_distance(_ORIGIN, old[i] - old[j], new[i] - new[j])
    moves = np.zeros(len(old), dtype=bool)
    moves[list(group)] = True
    return bool(np.all(distance >= np.where(moves[i] | moves[j], moving, minimum)))


def _enumerated(old: np.ndarray, new: np.ndarray, minimum: float, moving_m: float | None) -> list | None:
    """The former ``stage_transition``: every group, largest first, every pair checked for each."""
    current = np.array(old, dtype=float)
    stages = []
    close = np.abs(current - new) <= 1e-8 + 1e-5 * np.abs(new)
    moving = [int(i) for i in np.flatnonzero(~(close[:, 0] & close[:, 1]))]
    while moving:
        chosen = None
        for size in range(len(moving), 0, -1):
            for group in combinations(moving, size):
                after = current.copy()
                after[list(group)] = new[list(group)]
                if _keeps(current, after, group, minimum, moving_m):
                    chosen = group
                    break
            if chosen is not None:
                break
        if chosen is None:
            return None
        current = current.copy()
        current[list(chosen)] = new[list(chosen)]
        stages.append(current)
        moving = [i for i in moving if i not in chosen]
    return stages


def _offsets(count: int) -> st.SearchStrategy[np.ndarray]:
    """Offsets on a half-metre lattice in a box small enough that moves often meet."""
    cell = st.tuples(st.integers(-12, 12), st.integers(-12, 12))
    return st.lists(cell, min_size=count, max_size=count, unique=True).map(lambda c: 0.5 * np.array(c, float))


@st.composite
def _transitions(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, float, float | None]:
    count = draw(st.integers(2, 8))
    old = draw(_offsets(count))
    new = draw(_offsets(count))
    holders = draw(st.lists(st.booleans(), min_size=count, max_size=count))
    new[np.array(holders)] = old[np.array(holders)]  # some vehicles keep their slots
    minimum = draw(st.sampled_from([0.5, 1.0, 1.5, 2.0]))
    moving = draw(st.sampled_from([None, minimum - 0.2, minimum + 0.15, minimum + 0.6]))
    return old, new, minimum, moving


@settings(max_examples=200, deadline=None, derandomize=True)
@given(_transitions())
def test_the_search_stages_exactly_as_the_enumeration(case: tuple) -> None:
    old, new, minimum, moving = case
    expected = _enumerated(old, new, minimum, moving)
    found = stage_transition(old, new, minimum, moving)
    if expected is None:
        assert found is None
        return
    assert found is not None and len(found) == len(expected)
    for stage, reference in zip(found, expected, strict=True):
        assert np.array_equal(stage, reference)


# Generator seed 0 (14 vehicles): a split team's return to its grid that no order of moves makes
# safe (min separation 1.3 m, 1.45 m for moving pairs). ``check`` met 187 such returns; the
# enumeration tried every group of every size for each (0.4 s here, 214 s of that ``check``'s 244).
SEED_0_RETURN = (
    [
        [0.0, 0.0],
        [-8.189337533656259, -2.3623972197991385],
        [-13.864894911764656, 1.7349248871140268],
        [-6.937687747886053, 3.6219454320615765],
        [-10.43715193345279, 3.683186055308996],
        [-10.49839255670021, 0.1837218697422591],
        [-5.351558844602054, -4.411058273255722],
        [-2.5137801555478574, -6.459719326712304],
        [0.323998533506343, -8.508380380168887],
        [-16.702673600818855, 3.783585940570606],
        [-11.027116222710458, -0.31373616634255597],
        [-10.375911310205371, 7.182650240875733],
        [-3.499464185566737, 0.061240623247419704],
        [-6.998928371133473, 0.12248124649483938],
    ],
    [
        [0.0, 0.0],
        [-6.998928371133474, 0.12248124649483941],
        [-10.437151933452792, 3.683186055308996],
        [0.18372186974225913, 10.498392556700212],
        [-6.876447124638635, 7.121409617628314],
        [-6.937687747886055, 3.6219454320615765],
        [-3.4382235623193176, 3.560704808814157],
        [-3.499464185566737, 0.061240623247419704],
        [0.061240623247419704, 3.499464185566737],
        [-10.375911310205373, 7.182650240875733],
        [-10.498392556700212, 0.18372186974225913],
        [-3.3157423158244783, 10.559633179947632],
        [0.12248124649483941, 6.998928371133474],
        [-3.376982939071898, 7.060168994380894],
    ],
)


def test_generator_seed_0s_refused_return_is_refused_alike() -> None:
    old, new = (np.array(offsets) for offsets in SEED_0_RETURN)
    assert _enumerated(old, new, 1.3, 1.45) is None
    assert stage_transition(old, new, 1.3, 1.45) is None
