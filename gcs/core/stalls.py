"""The spans of swarm time over which an agent's own loop was held up, and the time it watched.

A silence is evidence only over time the agent was running to see it. In real time a host that
pauses a whole machine for half a second (a VM snapshot, a kernel stall, the scheduler starving
every process at once) stops the simulator or the radio's peer *and* the agent together; when the
agent resumes, its vehicle's newest sample and its neighbours' newest states are all half a second
old, and an age judged on the swarm clock alone found all sixteen vehicles of a soak lost in the
same step. Sixteen radios do not fail within one control period: the GCS's side stopped.

So the ages that decide a loss count only *watched* time: the span minus the stalls within it,
where a stall is a gap between two consecutive flight steps longer than ``min_stall_us`` (each
stall counts from one control period after the last step it ran to the step it resumed at). A
vehicle that really falls silent is still found, once the agent has watched ``vehicle_loss_s`` of
its silence; a stall only delays that by its own length. Gaps shorter than ``min_stall_us`` are
a loaded host's jitter and count as watched, so that a slow agent is never slower to notice.
"""

from __future__ import annotations

import collections


class StallLedger:
    """The stalls of one agent's flight loop, newest last (module docstring).

    Args:
        period_us: the control period.
        min_stall_us: the shortest gap between two steps that counts as a stall.
        horizon_us: how far back stalls are kept. An age longer than this counts the stalls
            before it as watched, which can only find a loss sooner, and only of a silence many
            times ``vehicle_loss_s`` long.
    """

    def __init__(self, period_us: int, min_stall_us: int, horizon_us: int) -> None:
        self._period_us, self._min_stall_us, self._horizon_us = period_us, min_stall_us, horizon_us
        self._last_us: int | None = None
        self._stalls: collections.deque[tuple[int, int]] = collections.deque()  # (from_us, to_us)

    def step(self, t_us: int) -> None:
        """The loop runs step ``t_us`` (steps come in increasing order)."""
        last = self._last_us
        if last is not None and t_us - last > self._min_stall_us:
            self._stalls.append((last + self._period_us, t_us))
        self._last_us = t_us
        while self._stalls and self._stalls[0][1] < t_us - self._horizon_us:
            self._stalls.popleft()

    def watched_us(self, since_us: float, t_us: int) -> float:
        """The part of ``[since_us, t_us]`` the loop was running to watch (the span less its stalls)."""
        stalled = sum(max(0, min(end, t_us) - max(start, since_us)) for start, end in self._stalls)
        return (t_us - since_us) - stalled
