"""The neighbour graph of a team once vehicles are lost: edges through them removed, and every
survivor left without a path to its team leader linked back, by a rule every agent evaluates alike.

The rule: drop every edge with a lost end. Then, while some survivor has no path to its team's
leader (along edges ``(i, j)``, i hears j, through its own team), link the stranded vehicle and the
vehicle already linked to the leader that are nearest each other in the formation (their slots,
which every agent knows from the epoch; ties: the lower system ids) with a two-way edge, and look
again. Each new edge joins a stranded vehicle to the leader's part of the graph, so this ends after
at most one edge per stranded vehicle, and every survivor then has a path to its leader: the graph
passes :func:`protocols.graph.check_leader_paths`. Linking by slot distance keeps the new
neighbours near each other, as ``nearest_k`` and the planner's graphs do. Pure: numpy only.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

Edge = tuple[int, int]


@dataclass(frozen=True)
class RepairedGraph:
    """A repaired neighbour graph.

    Attributes:
        edges: every edge of the graph, sorted.
        removed: the edges dropped because an end was lost.
        added: the two-way links made for stranded survivors, ``(stranded, linked)`` each.
    """

    edges: tuple[Edge, ...]
    removed: tuple[Edge, ...]
    added: tuple[Edge, ...]


def linked_to_leader(team: Iterable[int], leader: int, edges: Iterable[Edge]) -> set[int]:
    """The members of ``team`` with a path to ``leader`` along ``edges`` through the team."""
    members = set(team) | {leader}
    heard_by: dict[int, list[int]] = {}
    for i, j in edges:
        if i in members and j in members:
            heard_by.setdefault(j, []).append(i)
    reached, frontier = {leader}, [leader]
    while frontier:
        j = frontier.pop()
        for i in heard_by.get(j, ()):
            if i not in reached:
                reached.add(i)
                frontier.append(i)
    return reached


def repair(
    team_of: Mapping[int, int],
    leader_of_team: Mapping[int, int],
    edges: Iterable[Edge],
    slots_m: Mapping[int, tuple[float, float, float]],
) -> RepairedGraph:
    """The graph of the survivors (module docstring).

    Args:
        team_of: the surviving vehicles' teams (lost vehicles left out).
        leader_of_team: each team's leader, a survivor.
        edges: the graph in force, lost vehicles' edges included.
        slots_m: every survivor's slot, ENU metres, in one frame per team (the epoch's offsets).
    """
    kept, removed = [], []
    for edge in edges:
        (kept if edge[0] in team_of and edge[1] in team_of else removed).append(edge)
    graph = set(kept)
    added: list[Edge] = []
    for team, leader in sorted(leader_of_team.items()):
        members = sorted(s for s, t in team_of.items() if t == team)
        while True:
            reached = linked_to_leader(members, leader, graph)
            stranded = [s for s in members if s not in reached]
            if not stranded:
                break
            _, u, v = min(
                (float(np.linalg.norm(np.subtract(slots_m[u], slots_m[v]))), u, v)
                for u in stranded
                for v in sorted(reached)
            )
            graph |= {(u, v), (v, u)}
            added.append((u, v))
    return RepairedGraph(tuple(sorted(graph)), tuple(sorted(removed)), tuple(added))
