"""The leader's reference r(t): climb, a smooth path through waypoints, an optional descent.

The path is a chain of straight segments (ENU metres). Each is flown rest to rest with a smooth
trapezoidal speed profile whose acceleration ramps as ``A sin²(π t / T)``: acceleration and jerk
are continuous (the position is C³) and bounded by ``max_acc_mps2`` and ``π A / T``, so followers
that feed their neighbours' accelerations forward never see a step. Stopping at every corner keeps
the formation rigid through turns (a rigid formation cannot turn a corner at speed without its
outer vehicles speeding up).

A reference can start from a moving state (a team leader after a topology switch): the mismatch
between the current velocity/acceleration and the path's rest start is blended away with a quintic
that is zero, with zero first and second derivatives, after ``blend_s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_MIN_SEGMENT_M = 1e-6


@dataclass(frozen=True)
class ReferenceSample:
    """Position (m), velocity (m/s) and acceleration (m/s²) of a reference, ENU, shape (3,) each."""

    pos_enu_m: FloatArray
    vel_enu_mps: FloatArray
    acc_enu_mps2: FloatArray


@dataclass(frozen=True)
class ReferenceProfile:
    """Speeds and acceleration of the reference.

    Attributes:
        cruise_speed_mps: speed along the waypoint segments.
        climb_speed_mps: speed of the initial vertical climb.
        descent_speed_mps: speed of the final vertical descent.
        max_acc_mps2: peak acceleration of every speed ramp (the ramp lasts ``2 v / max_acc``).
    """

    cruise_speed_mps: float = 1.0
    climb_speed_mps: float = 1.0
    descent_speed_mps: float = 0.5
    max_acc_mps2: float = 1.0

    def __post_init__(self) -> None:
        for name in ("cruise_speed_mps", "climb_speed_mps", "descent_speed_mps", "max_acc_mps2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"ReferenceProfile.{name} must be a positive number, got {value}")


@dataclass(frozen=True)
class _Segment:
    """One rest-to-rest straight segment: start point, unit direction, length and speed profile."""

    t0_s: float
    start: FloatArray
    direction: FloatArray
    length_m: float
    speed_mps: float
    acc_mps2: float
    ramp_s: float
    cruise_s: float

    @property
    def duration_s(self) -> float:
        return 2.0 * self.ramp_s + self.cruise_s

    def arc(self, tau: float) -> tuple[float, float, float]:
        """Distance, speed and acceleration along the segment at ``tau`` seconds after its start."""
        a, ramp, v = self.acc_mps2, self.ramp_s, self.speed_mps
        ramp_length = 0.25 * a * ramp * ramp
        if tau <= ramp:
            return _ramp(tau, a, ramp)
        if tau <= ramp + self.cruise_s:
            return ramp_length + v * (tau - ramp), v, 0.0
        back = self.duration_s - tau
        s, speed, acc = _ramp(max(back, 0.0), a, ramp)
        return self.length_m - s, speed, -acc


def _ramp(tau: float, a: float, ramp: float) -> tuple[float, float, float]:
    """Distance, speed, acceleration ``tau`` seconds into a ``A sin²(π τ / T)`` acceleration ramp."""
    w = 2.0 * np.pi / ramp
    s = a * (0.25 * tau * tau + (np.cos(w * tau) - 1.0) / (2.0 * w * w))
    v = a * (0.5 * tau - np.sin(w * tau) / (2.0 * w))
    return float(s), float(v), float(a * np.sin(0.5 * w * tau) ** 2)


def _segment(t0_s: float, start: FloatArray, end: FloatArray, speed: float, max_acc: float) -> _Segment:
    delta = end - start
    length = float(np.linalg.norm(delta))
    # A segment too short to reach ``speed`` peaks lower: 2 ramps of v²/A each cover it exactly.
    speed = min(speed, float(np.sqrt(0.5 * length * max_acc)))
    ramp = 2.0 * speed / max_acc
    cruise = (length - 2.0 * speed * speed / max_acc) / speed
    return _Segment(t0_s, start, delta / length, length, speed, max_acc, ramp, max(cruise, 0.0))


def _blend_coefficients(dv: FloatArray, da: FloatArray, blend_s: float) -> FloatArray:
    """Quintic per axis with value 0, slope ``dv`` and curvature ``da`` at 0, and all three 0 at T."""
    t = blend_s
    # b(τ) = dv τ + da τ²/2 + c3 τ³ + c4 τ⁴ + c5 τ⁵ with b(T) = b'(T) = b''(T) = 0.
    matrix = np.array([[t**3, t**4, t**5], [3 * t**2, 4 * t**3, 5 * t**4], [6 * t, 12 * t**2, 20 * t**3]])
    rhs = -np.stack([dv * t + 0.5 * da * t * t, dv + da * t, da])
    return np.linalg.solve(matrix, rhs)


class LeaderReference:
    """A leader's reference trajectory, sampled with :meth:`sample`; immutable after construction.

    Args:
        start_pos_enu_m: where the reference starts (usually the leader's current position).
        waypoints_enu_m: (M, 3) points flown through in order after the climb (M ≥ 0).
        profile: speeds and acceleration.
        t0_s: time at which the reference starts (same clock as :meth:`sample`).
        climb_altitude_m: if given, first climb vertically to this z (skipped when already there).
        land_altitude_m: if given, end with a vertical descent at the last point to this z.
        start_vel_enu_mps: current velocity, blended into the path (default at rest).
        start_acc_enu_mps2: current acceleration, blended into the path (default zero).
        blend_s: how long the blend of a moving start lasts; default ``max(1 s, 2 |v| / max_acc)``.
    """

    def __init__(
        self,
        start_pos_enu_m: ArrayLike,
        waypoints_enu_m: ArrayLike,
        profile: ReferenceProfile,
        *,
        t0_s: float = 0.0,
        climb_altitude_m: float | None = None,
        land_altitude_m: float | None = None,
        start_vel_enu_mps: ArrayLike | None = None,
        start_acc_enu_mps2: ArrayLike | None = None,
        blend_s: float | None = None,
    ) -> None:
        start = np.array(start_pos_enu_m, dtype=float).reshape(3)
        points = [start]
        speeds: list[float] = []
        if climb_altitude_m is not None:
            points.append(np.array([start[0], start[1], climb_altitude_m]))
            speeds.append(profile.climb_speed_mps)
        for waypoint in np.array(waypoints_enu_m, dtype=float).reshape(-1, 3):
            points.append(waypoint)
            speeds.append(profile.cruise_speed_mps)
        if land_altitude_m is not None:
            last = points[-1]
            points.append(np.array([last[0], last[1], land_altitude_m]))
            speeds.append(profile.descent_speed_mps)
        if not np.all(np.isfinite(np.stack(points))):
            raise ValueError("reference points must be finite")
        segments: list[_Segment] = []
        t = float(t0_s)
        for a, b, speed in zip(points[:-1], points[1:], speeds, strict=True):
            if np.linalg.norm(b - a) > _MIN_SEGMENT_M:
                segments.append(_segment(t, a, b, speed, profile.max_acc_mps2))
                t += segments[-1].duration_s
        self._segments = tuple(segments)
        self._t0_s = float(t0_s)
        self._end_s = t
        self._end_pos = points[-1]
        dv = np.zeros(3) if start_vel_enu_mps is None else np.array(start_vel_enu_mps, float).reshape(3)
        da = np.zeros(3) if start_acc_enu_mps2 is None else np.array(start_acc_enu_mps2, float).reshape(3)
        if blend_s is None:
            blend_s = max(1.0, 2.0 * float(np.linalg.norm(dv)) / profile.max_acc_mps2)
        self._blend_s = float(blend_s)
        self._blend_dv, self._blend_da = dv, da
        self._blend_c = _blend_coefficients(dv, da, self._blend_s)

    @property
    def t0_s(self) -> float:
        """Time the reference starts."""
        return self._t0_s

    @property
    def end_s(self) -> float:
        """Time the reference comes to rest at its last point (and stays there)."""
        return max(self._end_s, self._t0_s + self._blend_s)

    @property
    def end_pos_enu_m(self) -> FloatArray:
        """The last point of the path (after the descent, if there is one)."""
        return self._end_pos.copy()

    def sample(self, t_s: float) -> ReferenceSample:
        """Position, velocity and acceleration of the reference at ``t_s`` (held before and after)."""
        pos, vel, acc = self._path(t_s)
        tau = t_s - self._t0_s
        if 0.0 < tau < self._blend_s:
            c3, c4, c5 = self._blend_c
            dv, da = self._blend_dv, self._blend_da
            pos = pos + dv * tau + 0.5 * da * tau**2 + c3 * tau**3 + c4 * tau**4 + c5 * tau**5
            vel = vel + dv + da * tau + 3 * c3 * tau**2 + 4 * c4 * tau**3 + 5 * c5 * tau**4
            acc = acc + da + 6 * c3 * tau + 12 * c4 * tau**2 + 20 * c5 * tau**3
        elif tau <= 0.0:
            vel, acc = vel + self._blend_dv, acc + self._blend_da
        return ReferenceSample(pos, vel, acc)

    def _path(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        zero = np.zeros(3)
        for segment in self._segments:
            if t_s < segment.t0_s + segment.duration_s:
                s, v, a = segment.arc(max(t_s - segment.t0_s, 0.0))
                u = segment.direction
                return segment.start + u * s, u * v, u * a
        return self._end_pos.copy(), zero, zero.copy()
