"""A reference that brings a moving one to rest, for a swarm that has to hold where it is.

When a vehicle meets an obstacle the plan did not know, its reference must stop without a jump:
a step to a standing position would ask the position loop for a large acceleration at once and,
for a follower's leader, shake the whole formation. The braking reference starts from the
reference's position and velocity at the moment of the hold and eases the velocity to zero with
a smoothstep, so the acceleration rises from zero and falls back to zero:

    v(τ) = v₀ (1 − S(τ/T)),   S(x) = 3x² − 2x³,   p(τ) = p₀ + v₀ T (x − x³ + x⁴/2),

with the peak deceleration ``1.5 |v₀| / T`` set to ``max_decel_mps2``; it stops ``|v₀| T / 2``
beyond where it was. (The reference's own acceleration at that moment is dropped: the position
loop absorbs that small step.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.core.reference import ReferenceSample

_PEAK_OVER_MEAN = 1.5  # max |S'(x)| = 1.5 at x = ½


@dataclass(frozen=True)
class BrakingReference:
    """A reference decelerating from ``start`` at ``t0_s`` to rest (module docstring).

    Attributes:
        start: the reference being stopped, sampled at ``t0_s`` (ENU, SI).
        t0_s: when braking begins, seconds of simulated time.
        duration_s: how long braking lasts (0 when it was already at rest).
    """

    start: ReferenceSample
    t0_s: float
    duration_s: float

    @classmethod
    def from_sample(cls, start: ReferenceSample, t0_s: float, max_decel_mps2: float) -> BrakingReference:
        """Brake ``start`` from ``t0_s`` with a peak deceleration of ``max_decel_mps2`` (> 0)."""
        if not max_decel_mps2 > 0.0:
            raise ValueError(f"max_decel_mps2 must be positive, not {max_decel_mps2}")
        speed = float(np.linalg.norm(start.vel_enu_mps))
        return cls(start, t0_s, _PEAK_OVER_MEAN * speed / max_decel_mps2)

    @property
    def rest_pos_enu_m(self) -> np.ndarray:
        """Where the reference comes to rest, ENU metres."""
        return self.start.pos_enu_m + 0.5 * self.duration_s * np.asarray(self.start.vel_enu_mps, dtype=float)

    def sample(self, t_s: float) -> ReferenceSample:
        """Position, velocity and acceleration at ``t_s`` (the start before ``t0_s``, rest after)."""
        p0 = np.asarray(self.start.pos_enu_m, dtype=float)
        v0 = np.asarray(self.start.vel_enu_mps, dtype=float)
        if self.duration_s <= 0.0 or t_s >= self.t0_s + self.duration_s:
            return ReferenceSample(self.rest_pos_enu_m, np.zeros(3), np.zeros(3))
        x = max(t_s - self.t0_s, 0.0) / self.duration_s
        return ReferenceSample(
            p0 + v0 * self.duration_s * (x - x**3 + 0.5 * x**4),
            v0 * (1.0 - x * x * (3.0 - 2.0 * x)),
            -v0 * 6.0 * x * (1.0 - x) / self.duration_s,
        )
