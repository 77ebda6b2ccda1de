"""What the vehicles' sensors report: :class:`FleetTelemetry`, with optional seeded noise.

Rows are vehicles (N rows), vectors on the last axis, paper frame (ENU world, FLU body, Z-Y-X
Euler angles), SI units. The endpoint converts to MAVLink's NED with ``protocols.frames``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from sitl.core.params import SensorNoise

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class LandedState(IntEnum):
    """MAV_LANDED_STATE numbers."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True)
class FleetTelemetry:
    """One snapshot of every vehicle, as its sensors and autopilot report it.

    Attributes:
        t_us: simulated time, µs.
        pos_enu_m: (N, 3) position, m.
        vel_enu_mps: (N, 3) velocity, m/s.
        euler_rad: (N, 3) attitude [φ, θ, ψ], rad, each wrapped to [−π, π).
        euler_rates_rad_s: (N, 3) Euler-angle rates, rad/s (not body rates).
        thrust_n: (N,) collective thrust the rotors produce, N.
        rotor_speed_rad_s: (N, 4) rotor speeds ω1..ω4, rad/s.
        armed: (N,) armed flags.
        mode: (N,) ArduPilot Copter custom mode numbers.
        landed_state: (N,) MAV_LANDED_STATE numbers.
        crashed: (N,) crash flags.
        offboard_active: (N,) armed, GUIDED, following setpoints, not in failsafe.
        last_setpoint_t_us: (N,) time of the last attitude setpoint, µs; −1 when none yet.
        wind_enu_mps: (N, 3) the air velocity at the vehicle, m/s (exact, not a sensor).
    """

    t_us: int
    pos_enu_m: FloatArray
    vel_enu_mps: FloatArray
    euler_rad: FloatArray
    euler_rates_rad_s: FloatArray
    thrust_n: FloatArray
    rotor_speed_rad_s: FloatArray
    armed: BoolArray
    mode: NDArray[np.int64]
    landed_state: NDArray[np.int64]
    crashed: BoolArray
    offboard_active: BoolArray
    last_setpoint_t_us: NDArray[np.int64]
    wind_enu_mps: FloatArray


class SensorModel:
    """Adds white noise to the kinematic telemetry, one seeded stream per vehicle.

    Each vehicle draws from its own generator, so its noise sequence does not depend on how many
    other vehicles fly or on the order they are sampled.
    """

    def __init__(self, noise: SensorNoise, rngs: Sequence[np.random.Generator]) -> None:
        """``rngs`` has one generator per vehicle."""
        self._rngs = list(rngs)
        self.set_noise(noise)

    def set_noise(self, noise: SensorNoise) -> None:
        """Change the standard deviations (after a PARAM_SET)."""
        self._noise = noise
        self._sigma = np.repeat([noise.pos_m, noise.vel_mps, noise.euler_rad, noise.rate_rad_s], 3)

    def measure(
        self, pos: FloatArray, vel: FloatArray, euler: FloatArray, rates: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Noisy copies of (N, 3) position, velocity, attitude and rates (exact copies if no noise)."""
        if not self._noise.enabled:
            return pos.copy(), vel.copy(), euler.copy(), rates.copy()
        draws = np.stack([rng.standard_normal(12) for rng in self._rngs]) * self._sigma
        return pos + draws[:, 0:3], vel + draws[:, 3:6], euler + draws[:, 6:9], rates + draws[:, 9:12]
