"""The neighbour graph's repair (gcs.core.topology_repair): lost edges removed, stranded survivors
linked back by slot distance, and every survivor then has a path to its team leader."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.topology_repair import linked_to_leader, repair
from protocols.graph import check_leader_paths


def _both(*pairs: tuple[int, int]) -> list[tuple[int, int]]:
    return [e for a, b in pairs for e in ((a, b), (b, a))]


def test_edges_through_the_lost_vehicle_go_and_a_connected_rest_gets_none_new() -> None:
    edges = _both((1, 2), (1, 3), (2, 3), (3, 4))
    slots = {2: (-1.0, 0.0, 0.0), 3: (1.0, 0.0, 0.0), 4: (2.0, 0.0, 0.0)}
    graph = repair({2: 0, 3: 0, 4: 0}, {0: 2}, edges, slots)
    assert graph.edges == tuple(sorted(_both((2, 3), (3, 4))))
    assert set(graph.removed) == set(_both((1, 2), (1, 3)))
    assert graph.added == ()


def test_an_arm_cut_off_by_the_loss_is_linked_at_its_nearest_slot() -> None:
    # A V on nearest-2: the leader (1) was the only link between the arms 2-4-6 and 3-5-7.
    edges = _both((1, 2), (1, 3), (2, 4), (4, 6), (3, 5), (5, 7))
    slots = {2: (-2, 2, 0), 4: (-4, 4, 0), 6: (-6, 6, 0), 3: (-2, -2, 0), 5: (-4, -4, 0), 7: (-6, -6, 0)}
    team_of = dict.fromkeys(slots, 0)
    graph = repair(team_of, {0: 2}, edges, {k: tuple(map(float, v)) for k, v in slots.items()})
    assert graph.added == ((3, 2),)
    assert linked_to_leader(team_of, 2, graph.edges) == set(team_of)


def test_stranded_vehicles_link_within_their_own_team() -> None:
    # 2 linked 3 to its leader 1; 3's slot is nearest team 1's leader 4, but it follows 1.
    edges = _both((1, 2), (2, 3), (4, 5))
    slots = {1: (0.0, 0.0, 0.0), 3: (5.0, 0.0, 0.0), 4: (5.0, 0.1, 0.0), 5: (9.0, 0.0, 0.0)}
    graph = repair({1: 0, 3: 0, 4: 1, 5: 1}, {0: 1, 1: 4}, edges, slots)
    assert graph.added == ((3, 1),)
    assert linked_to_leader([1, 3], 1, graph.edges) == {1, 3}


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    n=st.integers(3, 12),
    data=st.data(),
)
def test_every_survivor_reaches_its_leader_after_any_loss(n: int, data: st.DataObject) -> None:
    ids = list(range(1, n + 1))
    pairs = data.draw(st.lists(st.tuples(st.sampled_from(ids), st.sampled_from(ids)), max_size=3 * n))
    edges = _both(*[(a, b) for a, b in pairs if a != b])
    lost = set(data.draw(st.lists(st.sampled_from(ids[1:]), max_size=n - 2)))
    survivors = [s for s in ids if s not in lost]
    slots = {
        s: (float(data.draw(st.integers(-5, 5))), float(data.draw(st.integers(-5, 5))), 0.0)
        for s in survivors
    }
    graph = repair(dict.fromkeys(survivors, 0), {0: 1}, edges, slots)
    assert all(a in survivors and b in survivors for a, b in graph.edges)
    index = {s: i for i, s in enumerate(survivors)}
    report = check_leader_paths(len(survivors), [(index[a], index[b]) for a, b in graph.edges], [0])
    assert report.unreachable == ()
    assert len(graph.added) <= len(survivors) - 1
