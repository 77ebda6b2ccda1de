"""When the simulator may advance simulated time: lockstep and real-time pacing.

This is the only SITL module that reads the wall clock. The simulator owns simulated time
(integer microseconds); a pacer only answers "how many wall-clock seconds until the next control
period may run", so the step loop can block in ``selectors`` for exactly that long and keep
serving sockets meanwhile.

* :class:`RealTimePacer` ties simulated time to the wall clock, optionally sped up.
* :class:`LockstepPacer` advances as soon as every vehicle under offboard control has answered the
  current step (ARCHITECTURE.md, "Lockstep"), or after a wall-clock grace period; with no vehicle
  under offboard control it falls back to real-time pacing so idle vehicles and tools see sane
  rates.

Both take the wall clock as a callable returning seconds, so tests can drive them with a fake.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from typing import Protocol

WallClock = Callable[[], float]
"""A monotonic wall clock in seconds."""

_US_PER_S = 1_000_000
# Falling further behind the wall clock than this re-anchors real-time pacing instead of running a
# burst of catch-up steps (a debugger pause or an overloaded machine must not make vehicles jump).
_MAX_LAG_S = 0.25


def monotonic_s() -> float:
    """The process's monotonic wall clock in seconds (the default :data:`WallClock`)."""
    return time.monotonic()


class ClockMode(enum.StrEnum):
    """How simulated time is paced."""

    LOCKSTEP = "lockstep"
    REALTIME = "realtime"


class Pacer(Protocol):
    """Decides when the next control period may be simulated."""

    def delay_s(self, sim_t_us: int, offboard_waiting: bool, all_answered: bool) -> float:
        """Wall-clock seconds to wait before advancing from ``sim_t_us`` (0 means advance now).

        Args:
            sim_t_us: current simulated time in microseconds.
            offboard_waiting: True when at least one vehicle is under offboard control.
            all_answered: True when every such vehicle has answered the step at ``sim_t_us``.
        """
        ...

    def advanced(self, sim_t_us: int) -> None:
        """Record that simulated time has just advanced to ``sim_t_us``."""
        ...


class RealTimePacer:
    """Paces simulated time to the wall clock times ``speedup`` (``math.inf``: as fast as possible).

    Args:
        speedup: simulated seconds per wall-clock second, > 0.
        wall_s: the wall clock.
    """

    def __init__(self, speedup: float = 1.0, wall_s: WallClock = monotonic_s) -> None:
        if not speedup > 0.0:
            raise ValueError(f"speed-up must be positive, got {speedup}")
        self._speedup = speedup
        self._wall_s = wall_s
        self._anchor: tuple[float, int] | None = None

    def reset(self) -> None:
        """Forget the anchor, so the next step starts a fresh wall-clock/simulated-time pairing."""
        self._anchor = None

    def delay_s(self, sim_t_us: int, offboard_waiting: bool = False, all_answered: bool = False) -> float:
        """Seconds until the wall clock reaches ``sim_t_us`` (see :class:`Pacer`); ignores answers."""
        if math.isinf(self._speedup):
            return 0.0
        now = self._wall_s()
        if self._anchor is None:
            self._anchor = (now, sim_t_us)
            return 0.0
        anchor_wall, anchor_sim_us = self._anchor
        due = anchor_wall + (sim_t_us - anchor_sim_us) / _US_PER_S / self._speedup
        delay = due - now
        if delay < -_MAX_LAG_S:
            self._anchor = (now, sim_t_us)
            return 0.0
        return max(delay, 0.0)

    def advanced(self, sim_t_us: int) -> None:
        """Real-time pacing keeps its anchor; nothing to record."""


class LockstepPacer:
    """Advances when every offboard vehicle has answered, or after ``grace_s`` of wall time.

    Args:
        grace_s: wall-clock seconds to wait for missing answers before advancing anyway, > 0.
        speedup: real-time factor used while no vehicle is under offboard control.
        wall_s: the wall clock.
    """

    def __init__(self, grace_s: float = 0.5, speedup: float = 1.0, wall_s: WallClock = monotonic_s) -> None:
        if not grace_s > 0.0:
            raise ValueError(f"grace period must be positive, got {grace_s} s")
        self._grace_s = grace_s
        self._wall_s = wall_s
        self._idle = RealTimePacer(speedup, wall_s)
        self._last_advance_wall_s = wall_s()

    def delay_s(self, sim_t_us: int, offboard_waiting: bool, all_answered: bool) -> float:
        """See :class:`Pacer`: zero once answered, else the rest of the grace period."""
        if not offboard_waiting:
            return self._idle.delay_s(sim_t_us)
        self._idle.reset()
        if all_answered:
            return 0.0
        return max(self._last_advance_wall_s + self._grace_s - self._wall_s(), 0.0)

    def advanced(self, sim_t_us: int) -> None:
        """Start the grace period of the new step."""
        self._last_advance_wall_s = self._wall_s()


def make_pacer(mode: ClockMode, speedup: float, grace_s: float, wall_s: WallClock = monotonic_s) -> Pacer:
    """The pacer for a clock mode (the CLI's ``--clock``, ``--speedup`` and ``--grace-s``)."""
    if ClockMode(mode) is ClockMode.LOCKSTEP:
        return LockstepPacer(grace_s, speedup, wall_s)
    return RealTimePacer(speedup, wall_s)
