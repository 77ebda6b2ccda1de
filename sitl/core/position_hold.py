"""The onboard position hold behind LOITER, takeoff, LAND, RTL and the setpoint-loss failsafe.

A cascade, as in real autopilots: position error → speed demand (proportional, limited to the
horizontal speed and climb/descent limits), speed error → acceleration demand (proportional and
integral, like ArduPilot's PSC velocity PI), acceleration → attitude and collective thrust through
the shared map :func:`protocols.thrust_vector.attitude_from_acceleration` (with the tilt and thrust
limits), which the backstepping attitude loop then tracks. Arrays are component-major, (3, N), ENU, SI.

The integral is what holds a vehicle on its target in a steady wind: with the proportional loops
alone it settles where ``k_pos k_vel e`` pays for the wind's drag, 0.32 m downwind in 3 m/s on the
SITL's airframe (``(c/m) w = 1.15 m/s²`` over 1.2 · 3.0). Anti-windup: the integral grows only
for the vehicles the caller says are airborne and holding (not on the ground, not idling, not in
offboard flight), not on an axis whose command the tilt or thrust limit cut, and within
:data:`MAX_INTEGRAL_MPS2`; the caller resets it when a hold begins.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from protocols.thrust_vector import ThrustLimits, attitude_from_acceleration
from sitl.core.params import AutopilotParams, VehicleParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

VEL_I_GAIN = 1.0
"""Integral gain of the velocity loop, (m/s²)/(m/s·s): with ``hold_vel_gain`` 3 /s and
``hold_pos_gain`` 1.2 /s the integral's pole sits near 0.3 /s, below the cascade's."""

MAX_INTEGRAL_MPS2 = 3.0
"""Bound on each axis of the integral (m/s²), 7.8 m/s of steady wind on the SITL's airframe."""


class PositionHold:
    """Position-hold cascade for N vehicles of one airframe."""

    def __init__(self, autopilot: AutopilotParams, vehicle: VehicleParams) -> None:
        """Take the gains and speed limits (autopilot) and mass, thrust, gravity (vehicle)."""
        self._params = autopilot
        self._limits = ThrustLimits(
            mass_kg=vehicle.mass_kg,
            max_thrust_n=vehicle.max_thrust_n,
            max_tilt_rad=math.radians(autopilot.max_tilt_deg),
            gravity_mps2=vehicle.gravity_mps2,
        )

    def velocity_demand(self, pos_enu_m: FloatArray, target_enu_m: FloatArray) -> FloatArray:
        """Speed demand (3, N) in m/s towards the targets, horizontal and vertical limits applied."""
        p = self._params
        demand = p.hold_pos_gain * (target_enu_m - pos_enu_m)
        horizontal = np.hypot(demand[0], demand[1])
        demand[:2] *= np.minimum(1.0, p.max_speed_xy_mps / np.maximum(horizontal, 1e-9))
        np.clip(demand[2], -p.max_descent_mps, p.max_climb_mps, out=demand[2])
        return demand

    def setpoint(
        self,
        vel_enu_mps: FloatArray,
        velocity_demand_mps: FloatArray,
        yaw_rad: FloatArray,
        *,
        integral_mps2: FloatArray,
        integrate: BoolArray,
        dt_s: float,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Attitude (3, N) in rad and thrust (N,) in N that track a speed demand (3, N) at a heading.

        Args:
            vel_enu_mps: measured velocities (3, N).
            velocity_demand_mps: speed demands (3, N), from :meth:`velocity_demand`.
            yaw_rad: headings (N,).
            integral_mps2: the velocity loop's integral (3, N) from the previous call.
            integrate: (N,) vehicles whose integral may grow this call (airborne and holding).
            dt_s: time since the previous call, s.

        Returns:
            ``(euler (3, N), thrust (N,), integral (3, N))``: the integral to hand to the next call.
        """
        error = velocity_demand_mps - vel_enu_mps
        acc = self._params.hold_vel_gain * error + integral_mps2
        euler, thrust = attitude_from_acceleration(acc.T, yaw_rad, self._limits)
        grown = np.clip(integral_mps2 + VEL_I_GAIN * dt_s * error, -MAX_INTEGRAL_MPS2, MAX_INTEGRAL_MPS2)
        # Conditional integration: not while the limits cut the command (the growth would only wind up).
        limited = (thrust >= self._limits.max_thrust_n * (1.0 - 1e-9)) | (
            np.hypot(acc[0], acc[1])
            > np.tan(self._limits.max_tilt_rad) * (acc[2] + self._limits.gravity_mps2)
        )
        grow = integrate & ~limited
        return euler.T, thrust, np.where(grow, grown, integral_mps2)
