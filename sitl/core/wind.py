"""The wind each vehicle feels: constant + discrete gusts + seeded Dryden turbulence.

``WindField.velocity(t_us, pos_enu_m)`` is a pure function of time and position once built: the
turbulence is a sum of sinusoids whose random phases are drawn at construction, so the same seed
gives the same wind however often or in whatever order it is sampled (lockstep replays exactly),
and no filter state is carried between calls.

Dryden turbulence (MIL-F-8785C), one-sided spectra in the temporal frequency ω (rad/s) for a
frozen field carried past at speed V (Taylor's hypothesis), axis x longitudinal, y and z
transverse:

    Φ_long(ω)  = σ² (2L/πV) / (1 + (Lω/V)²)
    Φ_trans(ω) = σ² (L/πV) (1 + 3(Lω/V)²) / (1 + (Lω/V)²)²

Each integrates to σ² over ω ∈ [0, ∞). A component is ``Σ_k √(2 Φ(ω_k) Δω_k) cos(ω_k t + φ_k)``
over ``TURBULENCE_TONES`` log-spaced frequencies between 0.01 and 100 V/L (≈ 99 % of the
variance), φ_k uniform on [0, 2π). With ``per_vehicle`` each vehicle draws its own phases from
its own stream; otherwise all share one field, each delayed by its position along the carrying
direction divided by V.

Arrays are component-major: positions and winds are (3, N), ENU, m and m/s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from protocols.world import Gust, Turbulence, Wind

FloatArray = NDArray[np.float64]

TURBULENCE_TONES = 32
_LOW, _HIGH = 0.01, 100.0  # tone band, in units of V/L


def gust_velocity(gust: Gust, t_s: float) -> FloatArray:
    """The ENU velocity (3,) in m/s that ``gust`` adds at time ``t_s`` seconds."""
    if not gust.start_s <= t_s < gust.end_s:
        return np.zeros(3)
    fraction = (t_s - gust.start_s) / (gust.end_s - gust.start_s)
    if gust.shape == "half_sine":
        scale = math.sin(math.pi * fraction)
    elif gust.shape == "one_minus_cosine":
        scale = 0.5 * (1.0 - math.cos(2.0 * math.pi * fraction))
    else:
        scale = 1.0
    return scale * np.asarray(gust.peak_mps, dtype=float)


def dryden_tones(turbulence: Turbulence) -> tuple[FloatArray, FloatArray]:
    """Frequencies (3, K) in rad/s and amplitudes (3, K) in m/s of the sum-of-sinusoids field."""
    speed = turbulence.reference_speed_mps
    omegas = np.empty((3, TURBULENCE_TONES))
    amplitudes = np.empty((3, TURBULENCE_TONES))
    edges_norm = np.geomspace(_LOW, _HIGH, TURBULENCE_TONES + 1)
    for axis in range(3):
        sigma = turbulence.intensity_mps[axis]
        length = turbulence.length_scale_m[axis]
        edges = edges_norm * speed / length
        omega = np.sqrt(edges[:-1] * edges[1:])
        width = np.diff(edges)
        a = length * omega / speed
        if axis == 0:
            psd = sigma**2 * (2.0 * length / (math.pi * speed)) / (1.0 + a**2)
        else:
            psd = sigma**2 * (length / (math.pi * speed)) * (1.0 + 3.0 * a**2) / (1.0 + a**2) ** 2
        omegas[axis] = omega
        amplitudes[axis] = np.sqrt(2.0 * psd * width)
    return omegas, amplitudes


class WindField:
    """The wind of one world, sampled for N vehicles."""

    def __init__(
        self,
        wind: Wind,
        vehicle_rngs: Sequence[np.random.Generator],
        shared_rng: np.random.Generator,
    ) -> None:
        """Draw the turbulence phases.

        Args:
            wind: the world's wind spec.
            vehicle_rngs: one generator per vehicle (its own stream), used with ``per_vehicle``.
            shared_rng: the stream of the shared field, used without ``per_vehicle``.
        """
        self._constant = np.asarray(wind.constant_mps, dtype=float)[:, None]
        self._gusts = tuple(wind.gusts)
        self._turbulence = wind.turbulence
        count = len(vehicle_rngs)
        if self._turbulence is None:
            return
        omegas, amplitudes = dryden_tones(self._turbulence)
        self._omega = omegas[:, :, None]
        self._amplitude = amplitudes
        shape = (3, TURBULENCE_TONES)
        if self._turbulence.per_vehicle:
            phases = np.stack([rng.uniform(0.0, 2.0 * math.pi, shape) for rng in vehicle_rngs], axis=-1)
        else:
            phases = np.repeat(shared_rng.uniform(0.0, 2.0 * math.pi, shape)[:, :, None], count, axis=-1)
        self._phase = phases
        horizontal = self._constant[:2, 0]
        norm = float(np.hypot(*horizontal))
        carry = horizontal / norm if norm > 0.0 else np.array([1.0, 0.0])
        self._carry_per_speed = carry / self._turbulence.reference_speed_mps

    @property
    def is_constant(self) -> bool:
        """True when the wind never changes (no gusts, no turbulence)."""
        return not self._gusts and self._turbulence is None

    @property
    def depends_on_position(self) -> bool:
        """True when the wind at a vehicle depends on where it is (a shared turbulence field)."""
        return self._turbulence is not None and not self._turbulence.per_vehicle

    def velocity(self, t_us: int, pos_enu_m: FloatArray) -> FloatArray:
        """The air velocity (3, N) in m/s at time ``t_us`` µs at the vehicles' positions (3, N)."""
        return self.velocities(np.array([t_us]), pos_enu_m)[0]

    def velocities(self, times_us: NDArray[np.int64], pos_enu_m: FloatArray) -> FloatArray:
        """The air velocity (S, 3, N) in m/s at each of S times (µs) at the positions (3, N).

        For a wind that does not depend on position (:attr:`depends_on_position`), this is the
        wind the vehicles meet over the next S physics steps wherever they fly.
        """
        count = pos_enu_m.shape[1]
        t_s = np.asarray(times_us, dtype=np.int64) * 1e-6
        base = np.repeat(self._constant.T, t_s.size, axis=0)  # (S, 3)
        for gust in self._gusts:
            for k, t in enumerate(t_s.tolist()):
                base[k] += gust_velocity(gust, t)
        result = np.repeat(base[:, :, None], count, axis=2)
        if self._turbulence is not None:
            if self._turbulence.per_vehicle:
                t_local = np.repeat(t_s[:, None], count, axis=1)
            else:
                t_local = t_s[:, None] - self._carry_per_speed @ pos_enu_m[:2]
            angle = self._omega[None] * t_local[:, None, None, :] + self._phase[None]
            result += np.einsum("ak,sakn->san", self._amplitude, np.cos(angle))
        return result
