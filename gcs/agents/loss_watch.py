"""Which of an agent's neighbours are lost, judged at every flight step from what its channel shows.

A neighbour is lost when (``docs/RESILIENCE.md``):

- its agent says so: a state without the OFFBOARD flag (its vehicle left the offboard mode,
  disarmed, reported a failsafe, or its own telemetry stopped: LINK_LOST);
- its agent left the channel (zenoh withdrew its liveliness token: the process ended, or its
  host went silent for the transport lease);
- it has published nothing for ``safety.vehicle_loss_s`` of the *swarm clock*: states carry swarm
  time, and the age is the step's time minus the newest state's, so in lockstep it is simulated
  time. In real time only the time this agent's own loop was running to watch counts (a pause of the
  whole host ages every state at once; :mod:`gcs.core.stalls`). In lockstep a neighbour that still
  gates the simulator's clock (a healthy agent, however loaded its CPU) cannot age: the clock waits
  for its answer, and only the simulator's wall-clock grace moves it on without it, one control
  period a grace period (5 s by default), so looking lost would take ``vehicle_loss_s / control
  period`` graces in a row (100 s of a frozen agent at the defaults). A vehicle that no longer gates
  the clock (a dead radio) ages at the simulator's pace.

In lockstep a neighbour whose state of the previous step is missing is a *suspect*: the step
waits for everyone else but not for it (its newest state stands in), so that the simulated clock,
which no longer waits for a silent vehicle, can show whether it ages. A suspect that publishes
again is waited for again.
"""

from __future__ import annotations

import math

from gcs.agents.neighbours import NeighbourChannel
from gcs.core.stalls import StallLedger
from protocols.codec import StateFlags

_OFFBOARD_BIT = int(StateFlags.OFFBOARD)
_LINK_LOST_BIT = int(StateFlags.LINK_LOST)


class LossWatch:
    """The loss judgement of one agent's flight (module docstring).

    Args:
        channel: the agent's neighbour channel.
        vehicle_loss_us: the silence after which a neighbour is lost, swarm-clock microseconds.
        period_us: the control period.
        start_t_us: the first flight step (states from before it are the ground's).
        stalls: the agent's own stalls (real time): a neighbour's age counts only the time this
            agent watched (:mod:`gcs.core.stalls`); None counts all of it (lockstep).
    """

    def __init__(
        self,
        channel: NeighbourChannel,
        vehicle_loss_us: int,
        period_us: int,
        start_t_us: int,
        *,
        stalls: StallLedger | None = None,
    ) -> None:
        self._channel = channel
        self._stalls = stalls
        self._loss_us, self._period_us, self._start_us = vehicle_loss_us, period_us, start_t_us
        self._since: dict[int, int] = {}  # each watched neighbour: the step it was first watched at
        self.lost: dict[int, str] = {}  # sysid -> why, in the order they were found
        self.suspects: frozenset[int] = frozenset()

    def watch(self, ids: frozenset[int], t_us: int) -> None:
        """Judge ``ids`` from step ``t_us`` on (the neighbours of the epoch in force)."""
        self._since = {sysid: self._since.get(sysid, t_us) for sysid in ids}

    def judge(self, t_us: int) -> dict[int, str]:
        """The neighbours found lost at step ``t_us`` (sysid -> why), and update the suspects."""
        found: dict[int, str] = {}
        departed = self._channel.departed()
        suspects = set()
        for sysid, since_us in sorted(self._since.items()):
            if sysid in self.lost:
                continue
            entry = self._channel.latest(sysid)
            state = entry[0] if entry is not None else None
            last_us = state.t_us if state is not None else -math.inf
            if state is not None and state.t_us >= self._start_us and not int(state.flags) & _OFFBOARD_BIT:
                why = "lost its link" if int(state.flags) & _LINK_LOST_BIT else "left the formation"
                found[sysid] = f"{why} (its agent said so at t={state.t_us / 1e6:.2f} s)"
            elif sysid in departed:
                found[sysid] = "left the neighbour channel (its agent ended)"
            elif self._watched_us(max(last_us, since_us), t_us) >= self._loss_us:
                heard = "nothing" if state is None else f"no state since t={last_us / 1e6:.2f} s"
                found[sysid] = f"sent {heard} ({self._loss_us / 1e6:g} s without a state)"
            elif last_us < t_us - self._period_us:
                suspects.add(sysid)
        self.lost.update(found)
        self.suspects = frozenset(suspects)
        return found

    def readmit(self, ids: frozenset[int]) -> None:
        """Take ``ids`` for flying again (a partition healed): judged afresh from the next :meth:`watch`."""
        for sysid in ids:
            self.lost.pop(sysid, None)
            self._since.pop(sysid, None)

    def _watched_us(self, since_us: float, t_us: int) -> float:
        return t_us - since_us if self._stalls is None else self._stalls.watched_us(since_us, t_us)

    @property
    def absent(self) -> frozenset[int]:
        """The neighbours not to wait for: the lost and the suspects."""
        return self.suspects | frozenset(self.lost)
