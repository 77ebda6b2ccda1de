"""One agent's side of a network partition: what it hears of the vehicles it lost, and when it
announces or takes the rejoin (:mod:`gcs.flight.partition`).

The agent holds (its partition epoch's :class:`gcs.flight.hold.Hold`); each step it asks
:meth:`PartitionWatch.step`, which reads the newest states of every vehicle flying before the
partition from the channel (it subscribes to them all, the other side's included) and answers:
take this rejoin epoch now, the others flew on without us, or nothing yet. The announcer (the
lowest system id) publishes the rejoin epoch once every vehicle has been heard holding for
``safety.vehicle_loss_s``; the others wait for it.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.agents.neighbours import NeighbourChannel
from gcs.flight.partition import HealWatch, announcer, is_rejoin_epoch, rejoin_epoch, rejoin_number
from gcs.flight.program import FlightProgram
from protocols.codec import FormationEpoch


@dataclass(frozen=True)
class FlewOn:
    """The other side flew on without this one: the vehicles heard flying, not holding."""

    heard: tuple[int, ...]


class PartitionWatch:
    """The partition as one agent of a held side follows it (module docstring).

    Args:
        channel: the agent's neighbour channel.
        sysid: the agent's vehicle.
        before: the program flown before the burst of losses that the partition was.
        lost: the vehicles that burst took from this side.
        hold_t_us: the switch step of this side's partition epoch.
        fresh_us: ``safety.vehicle_loss_s``, microseconds: how fresh a state must be to count, and
            how long every vehicle must be heard holding before the rejoin.
        switch_after_us: how far after the step of the announcement the rejoin switches (``N + 1``
            control periods, as every announced epoch).
    """

    def __init__(
        self,
        channel: NeighbourChannel,
        sysid: int,
        before: FlightProgram,
        lost: frozenset[int],
        hold_t_us: int,
        *,
        fresh_us: int,
        switch_after_us: int,
    ) -> None:
        self._channel, self._before, self._hold_t_us = channel, before, hold_t_us
        self._announces = announcer(before, hold_t_us) == sysid
        self._switch_after_us = switch_after_us
        expected = frozenset(before.epoch(before.number_at(hold_t_us)).team_of) - {sysid}
        self.heal = HealWatch(expected, lost, hold_t_us, fresh_us)
        self.number = rejoin_number(before)
        channel.watch(expected)

    @property
    def before(self) -> FlightProgram:
        """The program the rejoin goes back to."""
        return self._before

    @property
    def lost(self) -> frozenset[int]:
        """The vehicles the partition took from this side."""
        return self.heal.lost

    def step(self, t_us: int) -> FormationEpoch | FlewOn | None:
        """At step ``t_us``: the rejoin epoch once its switch step has come, ``FlewOn`` when the others
        flew on without this side, else None (announcing the rejoin when it is this agent's to)."""
        latest = {}
        for sysid in self.heal.expected:
            entry = self._channel.latest(sysid)
            if entry is not None:
                latest[sysid] = (entry[0].t_us, int(entry[0].flags))
        self.heal.hear(t_us, latest)
        rejoin = self._channel.epoch(self.number)
        if is_rejoin_epoch(rejoin):
            assert rejoin is not None
            return rejoin if t_us >= rejoin.switch_t_us else None
        if self._announces and self.heal.healed(t_us):
            heard = ", ".join(str(s) for s in sorted(self.heal.lost))
            epoch = rejoin_epoch(
                self._before,
                self._hold_t_us,
                t_us + self._switch_after_us,
                f"vehicles {heard} heard holding again",
            )
            self._channel.publish_epoch(epoch)
            return None
        if self.heal.flew_on(t_us):
            return FlewOn(tuple(sorted(self.heal.lost)))
        return None
