"""One vehicle's clock placed on the GCS's swarm clock, fitted afterwards over its whole log (pure numpy).

A real autopilot stamps telemetry with ``time_boot_ms``, its own time since its own boot: another
phase for every vehicle, and a rate a few tens of ppm off (crystal error). The GCS logs each
record with its arrival time on its own clock. ``arrival − stamp = offset + delay``, and the
transport delay is never negative (queueing, jitter and a stalled reader only add to it), so the
*lower envelope* of ``arrival − stamp`` against the stamp is the delay-free offset, a straight line
whose slope is the drift.

The fit: the minimum of each window of ``window_us`` of vehicle time (a sample that met no
queueing: at 10-50 Hz telemetry a window holds tens of them), then the line of Moon, Skelly and
Towsley (*Estimation and removal of clock skew from network delay measurements*, INFOCOM 1999):
the line below every window minimum that is closest to them on the whole, i.e. the edge of their
lower convex hull above their mean time. Points above the envelope (a window in which every sample
was late, as when the GCS's reader stalled for seconds) are never on the lower hull, so they do
not move it; only a minimum below the true envelope could, and delays cannot make one. The fixed
part of the latency (a millisecond on loopback or a radio) stays in the offset: it is part of the
age of the data.

Unlike a GCS placing samples as they arrive, which can only follow the envelope causally, this fit
sees the whole log and draws one line through all of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

WINDOW_US = 2_000_000


@dataclass(frozen=True)
class ClockMap:
    """``swarm_us = stamp_us + offset_us + drift · (stamp_us − anchor_us)`` for one vehicle's stamps.

    Attributes:
        anchor_us: a vehicle time in the fitted span (the first window minimum's), microseconds.
        offset_us: swarm minus vehicle time at ``anchor_us``, microseconds.
        drift: the vehicle clock's rate error against the swarm clock (1e-4 is 100 ppm: the offset
            grows 100 µs per second of vehicle time).
    """

    anchor_us: float
    offset_us: float
    drift: float

    def swarm_us(self, stamp_us: ArrayLike) -> FloatArray:
        """Swarm times of vehicle stamps (microseconds, any shape)."""
        stamp = np.asarray(stamp_us, dtype=float)
        return stamp + self.offset_us + self.drift * (stamp - self.anchor_us)


def window_minima(
    stamp_us: ArrayLike, arrival_us: ArrayLike, window_us: int = WINDOW_US
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The sample of least ``arrival − stamp`` in each window of ``window_us`` of vehicle time.

    Returns its stamps and those least differences, in stamp order; samples need not be sorted.
    """
    stamp = np.asarray(stamp_us, dtype=np.int64)
    lag = np.asarray(arrival_us, dtype=np.int64) - stamp
    if stamp.size == 0:
        return stamp, lag
    window = (stamp - stamp.min()) // window_us
    order = np.lexsort((lag, window))
    first = order[np.concatenate(([True], window[order][1:] != window[order][:-1]))]
    return stamp[first], lag[first]


def _lower_hull(x: NDArray[np.int64], y: NDArray[np.int64]) -> list[int]:
    """Indices of the lower convex hull of points sorted by strictly increasing ``x`` (monotone chain)."""
    hull: list[int] = []
    for k in range(x.size):
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            # b is not below the segment a-k: drop it (integer cross product, exact).
            if int(x[b] - x[a]) * int(y[k] - y[a]) - int(y[b] - y[a]) * int(x[k] - x[a]) > 0:
                break
            hull.pop()
        hull.append(k)
    return hull


def fit_clock_map(stamp_us: ArrayLike, arrival_us: ArrayLike, window_us: int = WINDOW_US) -> ClockMap:
    """The lower-envelope line of ``arrival − stamp`` (module docstring) as a :class:`ClockMap`.

    Args:
        stamp_us: the vehicle's stamps of its samples (e.g. ``time_boot_ms · 1000``), microseconds.
        arrival_us: the swarm time each sample was logged at, microseconds.
        window_us: vehicle time over which one minimum is taken.

    One window gives a constant offset (no drift can be told from one point).

    Raises:
        ValueError: no samples.
    """
    x, y = window_minima(stamp_us, arrival_us, window_us)
    if x.size == 0:
        raise ValueError("no samples to fit a clock to")
    hull = _lower_hull(x, y)
    anchor = float(x[0])
    if len(hull) == 1:
        return ClockMap(anchor, float(y[hull[0]]), 0.0)
    # The optimal line is the hull edge over the mean stamp; the last edge when the mean is its end.
    edge = min(int(np.searchsorted(x[hull], x.mean(), side="right")), len(hull) - 1)
    a, b = hull[edge - 1], hull[edge]
    drift = float(y[b] - y[a]) / float(x[b] - x[a])
    return ClockMap(anchor, float(y[a]) + drift * (anchor - float(x[a])), drift)
