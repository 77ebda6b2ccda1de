"""The motor mixer: collective thrust and body torques to rotor speeds (the inverse of Eq. 12).

Eq. 12 is linear in the squared rotor speeds, ``u = M ω²``, with ``M`` invertible for kT, kD > 0,
so the mixer is ``ω² = M⁻¹ u`` clipped to what the motors can do, ``[0, ω_max²]``. Where no rotor
saturates the result reproduces ``u`` exactly; where one does, the vehicle gets less than it asked
for, as a real one would.

An optional first-order lag (time constant ``motor_tau_s``) makes the rotor speeds follow the
mixer's command instead of jumping to it; it is discretised exactly for a constant command over
a physics step: ``ω ← ω + (ω_cmd − ω)(1 − e^(−dt/τ))``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sitl.core.dynamics import ModelConstants
from sitl.core.params import VehicleParams

FloatArray = NDArray[np.float64]


class Mixer:
    """Turns ``[u1, u2, u3, u4]`` (4, N) into rotor speeds (4, N) for one airframe."""

    def __init__(self, vehicle: VehicleParams, constants: ModelConstants, dt_s: float) -> None:
        """Precompute M⁻¹, the speed limit and the lag factor for physics step ``dt_s`` seconds."""
        self._inverse = np.linalg.inv(constants.mix)
        self._max_sq = vehicle.omega_max_rad_s**2
        tau = vehicle.motor_tau_s
        self._lag = 1.0 if tau == 0.0 else -math.expm1(-dt_s / tau)

    @property
    def inverse(self) -> FloatArray:
        """M⁻¹ (4, 4), from ``[u1, u2, u3, u4]`` to squared rotor speeds."""
        return self._inverse

    @property
    def lag(self) -> float:
        """The fraction of the way to the command the rotors move per physics step (1: no lag)."""
        return self._lag

    def rotor_speed_sq(self, forces: FloatArray) -> FloatArray:
        """Squared rotor speeds (4, N) in (rad/s)² for ``[u1 N, u2 N, u3 N, u4 N·m]`` (4, N), clipped."""
        return np.clip(self._inverse @ forces, 0.0, self._max_sq)

    def update(self, rotor_speed_rad_s: FloatArray, forces: FloatArray) -> None:
        """Move the rotor speeds (4, N) in place towards the mix of ``forces`` over one step."""
        command = np.sqrt(self.rotor_speed_sq(forces))
        if self._lag == 1.0:
            rotor_speed_rad_s[...] = command
        else:
            command -= rotor_speed_rad_s
            command *= self._lag
            rotor_speed_rad_s += command
