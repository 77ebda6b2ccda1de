"""Who leads a team once its leader is lost: a rule every agent evaluates alike from the epoch it flies.

No vote and no central decision: every surviving agent knows the epoch in force (its teams, leaders
and neighbour graph, announced to all) and which vehicles are lost (announced in the loss epoch),
so each computes the same successor. The rule:

1. fewest hops to the lost leader in the epoch's neighbour graph (information flows along an
   edge ``(i, j)`` from ``j`` to ``i``, so hops are counted from the follower towards the leader,
   through surviving vehicles only): the vehicle that heard the leader most directly is the one
   the rest of the team already follows most closely, and its slot is nearest the lost reference
   in the graph's sense;
2. then the lowest system id.

A member that no path links to the lost leader ranks after every linked one (hops = infinity),
so a team always gets a leader while it has a member. Pure: the standard library only.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping


def hops_to(target: int, edges: Iterable[tuple[int, int]], through: Iterable[int]) -> dict[int, float]:
    """Hops from every vehicle of ``through`` to ``target`` along ``edges`` (``(i, j)``: i hears j).

    Paths pass only through ``through`` (the survivors); ``target`` itself is 0, an unreachable
    vehicle ``math.inf``.
    """
    allowed = set(through) | {target}
    heard_by: dict[int, list[int]] = {}
    for i, j in edges:
        if i in allowed and j in allowed:
            heard_by.setdefault(j, []).append(i)
    hops: dict[int, float] = dict.fromkeys(allowed, math.inf)
    hops[target] = 0
    queue = deque([target])
    while queue:
        j = queue.popleft()
        for i in heard_by.get(j, ()):
            if hops[i] == math.inf:
                hops[i] = hops[j] + 1
                queue.append(i)
    return hops


def elect(lost_leader: int, members: Iterable[int], edges: Iterable[tuple[int, int]]) -> int | None:
    """The successor of ``lost_leader`` among the surviving team ``members`` (module docstring), or
    None when no member survives."""
    candidates = sorted(set(members) - {lost_leader})
    if not candidates:
        return None
    hops = hops_to(lost_leader, edges, candidates)
    return min(candidates, key=lambda sysid: (hops[sysid], sysid))


def successors(
    team_of: Mapping[int, int],
    leader_of_team: Mapping[int, int],
    edges: Iterable[tuple[int, int]],
    lost: Iterable[int],
) -> dict[int, int]:
    """The leader of every team after ``lost`` are gone, by team: the same leader when it survives,
    else its successor by :func:`elect`; teams with no survivor are left out."""
    gone = set(lost)
    edge_list = list(edges)
    leaders: dict[int, int] = {}
    for team, leader in sorted(leader_of_team.items()):
        members = [s for s, t in team_of.items() if t == team and s not in gone]
        if leader not in gone:
            leaders[team] = leader
        elif (successor := elect(leader, members, edge_list)) is not None:
            leaders[team] = successor
    return leaders
