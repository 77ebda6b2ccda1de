"""What the swarm flies after losing vehicles: the repaired epochs, and the successor's glide onto
the lost swarm leader's path. Pure, so that every agent and the supervisor agree from one message.

A loss is announced as a *loss epoch* (:func:`loss_epoch`): numbered ``program.next_free_epoch``
like a hold epoch, taking effect ``(N + 1)`` control steps after the step the loss was noticed
(time for the announcement to reach every agent first), its ``cause`` starting with
:data:`LOSS_CAUSE`. It carries the epoch in force then, repaired; the vehicles it leaves out are
the lost ones. Every agent that receives it (and the supervisor) rebuilds the program after the
loss with :meth:`gcs.flight.program.FlightProgram.after_loss` and so derives the same repaired
epochs for the rest of the flight. A repair of one epoch (:func:`repair_epoch`):

- the lost vehicles leave every team; a team whose leader is lost gets its successor by the rule of
  :mod:`gcs.core.election` (fewest hops to the lost leader in the graph in force, then the lowest
  system id); a team with no survivor ends;
- the graph drops every edge through a lost vehicle and links stranded survivors back
  (:mod:`gcs.core.topology_repair`);
- the offsets of a team with a new leader are re-expressed from it (``dᵢ − d_new``), so no slot
  moves: the formation error does not jump.

Majority rule: a swarm flies on only while the vehicles left are more than half of those that
flew before the *burst* of losses (the losses within :data:`BURST_US` of each other count as one).
A network partition looks, from each side, like the loss of the other: both halves would fly on
alone to the same goal and meet when the network heals (measured in the multi-host tests: a
collision). With the rule the smaller side lands, and in an even split both do; vehicles lost
one at a time, seconds apart, are each a burst of their own.

The new leader's reference continues the one the lost leader was flying, from the slot the new
leader holds: for a team leader of an obstacle plan that is its own planned position (the plan
puts every vehicle on checked ground); for the swarm leader's successor it is the swarm
reference plus its slot, and the whole formation then glides by ``−d_new`` onto the lost leader's
path (:class:`Glide`, a quintic: no jump in position, velocity or acceleration, and no reversal:
the progress along the path is the reference's own), so that the successor reaches the goal.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gcs.core.election import successors
from gcs.core.reference import ReferenceSample
from gcs.core.topology_repair import repair
from protocols.codec import FormationEpoch

LOSS_CAUSE = "vehicle loss"
"""How every loss epoch's ``cause`` begins (holds and plan phases have other causes)."""
GLIDE_PEAK_MPS = 1.0
"""Peak speed of the formation's glide onto the lost leader's path, m/s: twice the paper's cruise
speed, well inside what a follower tracks (its peak acceleration is 5.8·d/T², 0.6 m/s² for S1's
2.8 m)."""
GLIDE_MIN_S = 2.0
"""Shortest glide, seconds (a successor already near the path)."""
BURST_US = 2_000_000
"""Losses whose loss epochs switch within this of each other are one burst for the majority rule,
microseconds: a partition's vehicles go silent together, and an agent that knows only some of
them (a sparse graph) announces the rest once the first loss epoch is flown, N + 1 steps later."""

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]  # position, velocity, acceleration, ENU (3,) each


@dataclass(frozen=True)
class Loss:
    """One loss event of a flight.

    Attributes:
        number: the loss epoch's number.
        t_us: its switch step: from here on the repair is flown.
        lost: the vehicles lost in this event.
        successor: the swarm leader's new leader when this event lost it, else None.
        glide_us: how long the formation glides onto the lost swarm leader's path (successor only).
        cause: the loss epoch's cause.
    """

    number: int
    t_us: int
    lost: frozenset[int]
    successor: int | None = None
    glide_us: int = 0
    cause: str = LOSS_CAUSE


def is_loss_epoch(epoch: FormationEpoch | None) -> bool:
    """True for a loss epoch (module docstring)."""
    return epoch is not None and epoch.cause.startswith(LOSS_CAUSE)


def loss_cause(lost: dict[int, str], noticed_t_us: int) -> str:
    """The cause of a loss epoch: who was lost (sysid: why) and when it was noticed."""
    what = "; ".join(f"vehicle {sysid} {why}" for sysid, why in sorted(lost.items()))
    return f"{LOSS_CAUSE}: {what} (noticed at t={noticed_t_us / 1e6:.2f} s)"


def repair_epoch(epoch: FormationEpoch, lost: frozenset[int]) -> FormationEpoch:
    """``epoch`` without the ``lost`` vehicles (module docstring); itself when none is in it."""
    if not lost & set(epoch.team_of):
        return epoch
    team_of = {s: t for s, t in epoch.team_of.items() if s not in lost}
    leaders = successors(epoch.team_of, epoch.leader_of_team, epoch.edges, lost)
    offsets = {s: epoch.offsets_enu_m[s] for s in team_of}
    for team, leader in leaders.items():
        if leader != epoch.leader_of_team[team]:
            base = epoch.offsets_enu_m[leader]
            for s, t in team_of.items():
                if t == team:
                    offsets[s] = tuple(float(a - b) for a, b in zip(offsets[s], base, strict=True))
    graph = repair(team_of, leaders, epoch.edges, offsets)
    return replace(
        epoch,
        team_of=team_of,
        leader_of_team=leaders,
        offsets_enu_m=offsets,
        edges=graph.edges,
        team_waypoints_enu_m={t: w for t, w in epoch.team_waypoints_enu_m.items() if t in leaders},
    )


def glide_us(distance_m: float, period_us: int) -> int:
    """The glide's duration for a shift of ``distance_m``, whole control steps (:data:`GLIDE_PEAK_MPS`)."""
    seconds = max(GLIDE_MIN_S, 1.875 * distance_m / GLIDE_PEAK_MPS)  # a quintic peaks at 1.875 d/T
    return -(-round(seconds * 1e6) // period_us) * period_us


def _ease(x: float) -> tuple[float, float, float]:
    """The quintic easing at progress ``x`` and its first two derivatives by ``x``."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    return (
        x**3 * (10.0 + x * (-15.0 + 6.0 * x)),
        30.0 * x**2 * (1.0 - x) ** 2,
        60.0 * x * (1.0 - x) * (1.0 - 2.0 * x),
    )


def glide_step(before: Triple, slot: Triple, t_us: int, loss: Loss) -> Triple:
    """The formation's shift after ``loss``: ``s = (1 − e)·before − e·slot``, with its rates.

    ``before`` is the shift before this loss (zero for the first), ``slot`` the successor's slot
    from the swarm leader (both with their rates), ``e`` the quintic easing over the glide from the
    loss's switch step. So the successor's reference, the swarm reference plus its slot plus the
    shift, starts where the successor flies and ends on the swarm reference itself.
    """
    duration_s = loss.glide_us / 1e6
    x = (t_us - loss.t_us) / loss.glide_us if loss.glide_us > 0 else 1.0
    e, de, dde = _ease(x)
    de, dde = (de / duration_s, dde / duration_s**2) if duration_s > 0 else (0.0, 0.0)
    (sp, sv, sa), (dp, dv, da) = before, slot
    return (
        (1.0 - e) * sp - e * dp,
        -de * sp + (1.0 - e) * sv - de * dp - e * dv,
        -dde * sp - 2.0 * de * sv + (1.0 - e) * sa - dde * dp - 2.0 * de * dv - e * da,
    )


def shifted(sample: ReferenceSample, *terms: Triple) -> ReferenceSample:
    """``sample`` plus the given (position, velocity, acceleration) terms."""
    pos, vel, acc = (
        np.array(v, dtype=float) for v in (sample.pos_enu_m, sample.vel_enu_mps, sample.acc_enu_mps2)
    )
    for p, v, a in terms:
        pos, vel, acc = pos + p, vel + v, acc + a
    return ReferenceSample(pos, vel, acc)
