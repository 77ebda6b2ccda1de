"""Tests of slot sets, slot assignment and staged transitions."""

from __future__ import annotations

import numpy as np

from gcs.core.topology_switch import (
    assign_slots,
    file_edges,
    line_slots,
    stage_transition,
    transition_min_distance,
)
from protocols.graph import check_leader_paths

DIAMOND = np.array([[0.0, 0.0], [-10.0, 10.0], [-20.0, 0.0], [-10.0, -10.0]])  # path frame, leader first


def test_line_slots() -> None:
    np.testing.assert_allclose(line_slots(3, 5.0), [[0, 0], [-5, 0], [-10, 0]])


def test_assignment_keeps_the_leader_and_does_not_cross() -> None:
    slot_of = assign_slots(DIAMOND, line_slots(4, 10.0), leader=0)
    assert slot_of[0] == 0
    assert sorted(slot_of.tolist()) == [0, 1, 2, 3]
    target = line_slots(4, 10.0)[slot_of]
    old, new = DIAMOND, target
    for i in range(4):
        for j in range(i + 1, 4):
            # Swapping any two vehicles' targets never lowers the total squared distance.
            swapped = new.copy()
            swapped[[i, j]] = swapped[[j, i]]
            assert np.sum((old - new) ** 2) <= np.sum((old - swapped) ** 2) + 1e-9


def test_assignment_with_the_leader_in_another_slot() -> None:
    slots = np.array([[5.0, 0.0], [0.0, 0.0], [-5.0, 0.0]])
    slot_of = assign_slots(np.array([[0.0, 0.0], [4.0, 1.0], [-4.0, -1.0]]), slots, leader=0, leader_slot=1)
    assert slot_of.tolist() == [1, 0, 2]


def test_transition_min_distance_is_exact_for_crossing_moves() -> None:
    old = np.array([[0.0, 0.0], [-10.0, -10.0]])
    new = np.array([[0.0, 0.0], [10.0, 10.0]])  # passes straight through the first vehicle
    assert transition_min_distance(old, new) == 0.0
    old = np.array([[-1.0, 0.0], [1.0, 0.0]])
    new = np.array([[-1.0, 5.0], [1.0, 5.0]])
    assert np.isclose(transition_min_distance(old, new), 2.0)


def test_staging_orders_moves_that_would_collide_together() -> None:
    old = np.array([[20.0, 0.0], [0.0, 0.0], [-5.0, 5.0]])
    new = np.array([[20.0, 0.0], [0.0, 10.0], [5.0, 5.0]])
    # Moving together, vehicles 1 and 2 meet at (0, 5); one after the other they stay 5 m apart.
    assert transition_min_distance(old, new) < 3.0
    stages = stage_transition(old, new, 3.0)
    assert stages is not None and len(stages) == 2
    np.testing.assert_allclose(stages[-1], new)
    previous = old
    for stage in stages:
        assert transition_min_distance(previous, stage) >= 3.0
        previous = stage


def test_staging_refuses_a_target_closer_than_the_separation() -> None:
    old = np.array([[0.0, 0.0], [-10.0, 0.0]])
    new = np.array([[0.0, 0.0], [-1.0, 0.0]])
    assert stage_transition(old, new, 3.0) is None


def test_file_edges_reach_the_head() -> None:
    edges = file_edges([2, 0, 3, 1])
    # Each with the one ahead (2-0, 0-3, 3-1), and every member with the head (2): one hop from it.
    assert edges == [(0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    assert check_leader_paths(4, edges, [2]).ok
    assert file_edges([5]) == [] and file_edges([5, 1]) == [(1, 5)]
