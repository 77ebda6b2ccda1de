"""The onboard position hold behind LOITER, takeoff, LAND, RTL and the setpoint-loss failsafe.

A cascade, as in real autopilots: position error → speed demand (proportional, limited to the
horizontal speed and climb/descent limits), speed error → acceleration demand (proportional),
acceleration → attitude and collective thrust through the shared map
:func:`protocols.thrust_vector.attitude_from_acceleration` (with the tilt and thrust limits), which
the backstepping attitude loop then tracks. Arrays are component-major, (3, N), ENU, SI.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from protocols.thrust_vector import ThrustLimits, attitude_from_acceleration
from sitl.core.params import AutopilotParams, VehicleParams

FloatArray = NDArray[np.float64]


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
        self, vel_enu_mps: FloatArray, velocity_demand_mps: FloatArray, yaw_rad: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Attitude (3, N) in rad and thrust (N,) in N that track a speed demand (3, N) at a heading."""
        acc = self._params.hold_vel_gain * (velocity_demand_mps - vel_enu_mps)
        euler, thrust = attitude_from_acceleration(acc.T, yaw_rad, self._limits)
        return euler.T, thrust
