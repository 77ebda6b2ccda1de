"""The formation frame's heading when it turns with the leader's path (Eq. 25, ``rotate_with_heading``).

The rule: the formation's "forward" (its frame's x axis) points along the leader reference's
horizontal velocity, ψ = atan2(v_y, v_x) in the paper's convention (0 faces east, counter-clockwise).
While the reference moves slower than :data:`MOVING_MPS` horizontally (the vertical climb, the
hover at the goal, the descent) the heading is held: before the path starts it is the path's first
heading, after it the last. The heading turns no faster than ``max_rate_rad_s`` (the caller gives
the cruise speed over the largest slot distance, so the outermost slot swings round a corner no
faster than the leader flies; a 90° corner with a slot 7 m out takes 11 s at 1 m/s), starting from
the leader's initial yaw. So a formation that flies north turns north during its climb, turns
with each corner of the path, and lands pointing where it last flew.

Pure: a table of headings sampled once from the reference, interpolated along the shortest turn.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from gcs.core.reference import ReferenceSample

MOVING_MPS = 0.05
_SAMPLE_S = 0.05


class PathHeading:
    """Heading of the formation frame along a reference (see the module docstring).

    Args:
        sample: the reference at a time in seconds.
        start_s, end_s: the span to tabulate (the flight); outside it the end values hold.
        initial_rad: the heading at ``start_s`` (the leader's yaw), and throughout when the
            reference never moves horizontally.
        max_rate_rad_s: the fastest turn of the formation frame.
    """

    def __init__(
        self,
        sample: Callable[[float], ReferenceSample],
        start_s: float,
        end_s: float,
        initial_rad: float,
        max_rate_rad_s: float,
    ) -> None:
        times = np.arange(start_s, max(end_s, start_s) + _SAMPLE_S, _SAMPLE_S)
        headings = np.full(times.shape, np.nan)
        for k, t in enumerate(times):
            vx, vy = sample(float(t)).vel_enu_mps[:2]
            if math.hypot(vx, vy) >= MOVING_MPS:
                headings[k] = math.atan2(vy, vx)
        moving = np.flatnonzero(np.isfinite(headings))
        if moving.size == 0:
            headings[:] = initial_rad
        else:
            headings[: moving[0]] = headings[moving[0]]  # before the path: its first heading
            for k in range(moving[0] + 1, headings.size):  # while hovering: the last one
                if not np.isfinite(headings[k]):
                    headings[k] = headings[k - 1]
        wanted = np.unwrap(np.concatenate([[initial_rad], headings]))
        limited = np.empty(times.shape)
        step = max_rate_rad_s * _SAMPLE_S
        limited[0] = previous = wanted[0]
        for k in range(1, times.size):
            previous += min(max(wanted[k + 1] - previous, -step), step)
            limited[k] = previous
        self._times = times
        self._headings = limited
        self._rates = np.gradient(limited, _SAMPLE_S) if limited.size > 1 else np.zeros(1)
        self._accels = np.gradient(self._rates, _SAMPLE_S) if limited.size > 1 else np.zeros(1)

    def at(self, t_s: float) -> float:
        """The heading at ``t_s`` in radians, wrapped to (−π, π]."""
        value = float(np.interp(t_s, self._times, self._headings))
        return math.atan2(math.sin(value), math.cos(value))

    def rate_at(self, t_s: float) -> tuple[float, float]:
        """The heading's rate (rad/s) and its rate of change (rad/s²) at ``t_s``."""
        return (
            float(np.interp(t_s, self._times, self._rates)),
            float(np.interp(t_s, self._times, self._accels)),
        )


def rotated_offsets(
    offsets_m: dict[int, tuple[float, float, float]], heading_rad: float, rate: float, accel: float
) -> tuple[dict, dict, dict]:
    """Formation-frame offsets turned by ``heading_rad`` into ENU, with their first and second
    time derivatives under a turn at ``rate`` rad/s changing at ``accel`` rad/s² (the consensus
    feeds the rates forward, so a turning formation's outer slots are tracked without lag)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    positions, rates, curvatures = {}, {}, {}
    for sysid, (x, y, z) in offsets_m.items():
        ex, ey = c * x - s * y, s * x + c * y
        positions[sysid] = (ex, ey, z)
        rates[sysid] = (-rate * ey, rate * ex, 0.0)
        curvatures[sysid] = (-accel * ey - rate * rate * ex, accel * ex - rate * rate * ey, 0.0)
    return positions, rates, curvatures
