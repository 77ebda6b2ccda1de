"""The successor rule (gcs.core.election): fewest hops to the lost leader, then the lowest id."""

from __future__ import annotations

import math

import pytest

from gcs.core.election import elect, hops_to, successors


def _both(*pairs: tuple[int, int]) -> list[tuple[int, int]]:
    return [e for a, b in pairs for e in ((a, b), (b, a))]


def test_hops_count_towards_the_leader_through_survivors_only() -> None:
    chain = _both((1, 2), (2, 3), (3, 4))
    assert hops_to(1, chain, [2, 3, 4]) == {1: 0, 2: 1, 3: 2, 4: 3}
    # Without vehicle 2 the chain is cut: 3 and 4 have no path to 1.
    assert hops_to(1, chain, [3, 4]) == {1: 0, 3: math.inf, 4: math.inf}


def test_hops_follow_who_hears_whom() -> None:
    # (i, j): i hears j. 2 hears 1, but 1 is heard by nobody else; 3 hears only 2.
    assert hops_to(1, [(2, 1), (3, 2)], [2, 3]) == {1: 0, 2: 1, 3: 2}
    assert hops_to(1, [(1, 2), (2, 3)], [2, 3]) == {1: 0, 2: math.inf, 3: math.inf}


@pytest.mark.parametrize(
    ("edges", "members", "expected"),
    [
        (_both((1, 2), (1, 3), (1, 4), (2, 3), (2, 4), (3, 4)), [2, 3, 4], 2),  # complete: lowest id
        (_both((1, 4), (4, 2), (2, 3)), [2, 3, 4], 4),  # the one hop neighbour beats lower ids
        (_both((1, 3), (1, 5), (3, 2)), [2, 3, 5], 3),  # two at one hop: the lower id
        (_both((2, 3)), [2, 3], 2),  # nobody heard the leader: the lowest id still leads
    ],
)
def test_elect(edges: list[tuple[int, int]], members: list[int], expected: int) -> None:
    assert elect(1, members, edges) == expected


def test_a_team_without_survivors_has_no_successor() -> None:
    assert elect(1, [1], []) is None
    team_of = {1: 0, 2: 0, 3: 1, 4: 1}
    leaders = successors(team_of, {0: 1, 1: 3}, _both((1, 2), (3, 4)), {3, 4})
    assert leaders == {0: 1}


def test_successors_replace_only_lost_leaders_and_elect_within_the_team() -> None:
    team_of = {1: 0, 2: 0, 3: 1, 4: 1, 5: 1}
    edges = _both((1, 2), (3, 4), (4, 5), (2, 3))
    assert successors(team_of, {0: 1, 1: 3}, edges, {3}) == {0: 1, 1: 4}
    # Simultaneous losses: the successor is elected among the survivors only.
    assert successors(team_of, {0: 1, 1: 3}, edges, {3, 4}) == {0: 1, 1: 5}
