"""A vehicle's clock mapped onto the GCS's swarm clock, from the arrival times of its stamps.

A real autopilot stamps its telemetry with ``time_boot_ms``: its own time since its own boot, with
its own phase, jitter and drift, unrelated to any other vehicle's. The GCS controls the swarm on
one clock of its own (the *swarm clock*), so each vehicle's stamps are mapped onto it.

Every sample arrives some transport delay after its stamp; the delay is never negative and its
minimum is the link's fixed latency. So ``arrival - stamp`` over a short window has its *lower
envelope* at ``offset + fixed latency``: the minimum of each window is a jitter-free reading of the
offset (the fixed latency, a millisecond on a radio or loopback, is part of the age of the data and
is what the GCS must extrapolate over anyway). Drift (crystal error, tens of ppm) moves that
envelope slowly; a straight line through the last few window minima follows it. A stamp that runs
backwards by more than a window means the autopilot rebooted: the estimate starts again.

Pure: the caller passes the arrival times, in microseconds of the swarm clock.
"""

from __future__ import annotations

from collections import deque

# Window over which the minimum of (arrival - stamp) is taken: long enough to hold a sample that
# met no queueing (at 10-50 Hz telemetry, tens of samples), short enough to follow drift.
WINDOW_US = 2_000_000
# Window minima kept for the drift line: 16 windows = 32 s.
_MINIMA = 16
# Stamps that go back by more than this mean a reboot.
_REBOOT_BACKSTEP_US = WINDOW_US


class ClockSync:
    """Offset (and drift) of one vehicle's clock against the swarm clock.

    ``to_swarm_us(stamp_us)`` gives the swarm time of a vehicle stamp; before the first sample it
    raises, since nothing is known yet.
    """

    def __init__(self) -> None:
        self._reset()

    def _reset(self) -> None:
        self._window_start_us: int | None = None
        self._window_min_us = 0
        self._window_stamp_us = 0
        self._minima: deque[tuple[int, int]] = deque(maxlen=_MINIMA)
        self._last_stamp_us: int | None = None
        self._offset_us = 0.0
        self._slope = 0.0  # d(offset)/d(stamp): the vehicle clock's rate error against ours
        self._anchor_stamp_us = 0
        self.samples = 0

    def update(self, stamp_us: int, arrival_us: int) -> None:
        """Take one sample: a vehicle stamp and the swarm time it arrived at."""
        if self._last_stamp_us is not None and stamp_us < self._last_stamp_us - _REBOOT_BACKSTEP_US:
            self._reset()  # a reboot: the old offset says nothing any more
        self._last_stamp_us = stamp_us
        delay_us = arrival_us - stamp_us
        self.samples += 1
        if self._window_start_us is None:
            self._window_start_us, self._window_min_us, self._window_stamp_us = stamp_us, delay_us, stamp_us
            self._set(stamp_us, delay_us, 0.0)
            return
        if delay_us <= self._window_min_us:
            self._window_min_us, self._window_stamp_us = delay_us, stamp_us
        if not self._minima:
            self._set(self._window_stamp_us, self._window_min_us, 0.0)  # first window: its running minimum
        if stamp_us - self._window_start_us >= WINDOW_US:
            self._minima.append((self._window_stamp_us, self._window_min_us))
            self._fit()
            self._window_start_us, self._window_min_us, self._window_stamp_us = stamp_us, delay_us, stamp_us

    def _set(self, anchor_stamp_us: int, offset_us: float, slope: float) -> None:
        self._anchor_stamp_us, self._offset_us, self._slope = anchor_stamp_us, offset_us, slope

    def _fit(self) -> None:
        """Offset at the newest window minimum, slope from a least-squares line through the minima."""
        points = self._minima
        last_stamp, last_offset = points[-1]
        if len(points) < 3:
            self._set(last_stamp, float(last_offset), 0.0)
            return
        n = len(points)
        mean_s = sum(s for s, _ in points) / n
        mean_o = sum(o for _, o in points) / n
        var = sum((s - mean_s) ** 2 for s, _ in points)
        slope = sum((s - mean_s) * (o - mean_o) for s, o in points) / var if var > 0 else 0.0
        # The line's value at the newest stamp: a single late window moves it less than the raw minimum.
        self._set(last_stamp, mean_o + slope * (last_stamp - mean_s), slope)

    @property
    def known(self) -> bool:
        """True once a sample has been taken."""
        return self.samples > 0

    def offset_us(self) -> float:
        """The current offset (swarm minus vehicle time) at the newest anchor, microseconds."""
        return self._offset_us

    def drift_ppm(self) -> float:
        """The vehicle clock's rate error against the swarm clock, in parts per million."""
        return self._slope * 1e6

    def to_swarm_us(self, stamp_us: int) -> int:
        """The swarm time of a vehicle stamp (microseconds).

        Raises:
            ValueError: no sample yet.
        """
        if not self.known:
            raise ValueError("no sample of this vehicle's clock yet")
        return round(stamp_us + self._offset_us + self._slope * (stamp_us - self._anchor_stamp_us))

    def to_vehicle_us(self, swarm_us: int) -> int:
        """The vehicle stamp that maps to ``swarm_us`` (the inverse of :meth:`to_swarm_us`)."""
        if not self.known:
            raise ValueError("no sample of this vehicle's clock yet")
        return round((swarm_us - self._offset_us + self._slope * self._anchor_stamp_us) / (1.0 + self._slope))
