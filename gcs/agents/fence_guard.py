"""The agent's side of the in-flight geofence: when to judge the floor, and what a breach ends.

``gcs.core.geofence.check_geofence`` says whether a vehicle is outside the mission's box or would
stop outside it if it braked now; this decides when it is asked and how. The floor is judged only
between the vehicle's first climb :data:`FLOOR_ARMING_M` past it and the descent (on the ground,
and while taking off or landing, a vehicle is below a raised floor by design; and a floor at ground
level is crossed both ways by a lifting-off vehicle's first centimetres: one armed by the first
millimetre above it landed a leader judged 0.02 m outside, z min 0 m, at lift-off). A vehicle
outside the fence is not flown on: its flight ends and it lands where it is. A breach merely ahead
(braking now, with the hold's deceleration, would stop outside) is not acted on: the reference
brakes by itself before the path's last point, which ``check`` holds inside the fence, and the
prediction would land a leader climbing at 1 m/s to 5 m under a 5.1 m ceiling (predicted stop 5.27
m from 4.5 m) that its reference stops at 5 m.
"""

from __future__ import annotations

from collections.abc import Sequence

from gcs.core.geofence import check_geofence
from gcs.flight.plan import reference_profile
from protocols.mission import Mission
from protocols.mission_models import Geofence

FLOOR_ARMING_M = 0.5
"""How far above the floor a vehicle must first climb before the floor is judged, metres."""


class FenceGuard:
    """One vehicle's geofence watch over a flight (module docstring).

    Args:
        fence: the mission's ``safety.geofence``.
        max_decel_mps2: the deceleration a brake from here would use (the hold's).
        descent_t_us: when the descent starts (the floor is no longer judged from then on).
    """

    def __init__(self, fence: Geofence, max_decel_mps2: float, descent_t_us: int) -> None:
        self._fence = fence
        self._decel = max_decel_mps2
        self._descent_t_us = descent_t_us
        self._above_floor = False

    @classmethod
    def of(cls, mission: Mission, descent_t_us: int) -> FenceGuard | None:
        """The guard of ``mission``'s geofence, or None when it has none."""
        fence = mission.safety.geofence
        if fence is None:
            return None
        return cls(fence, reference_profile(mission).max_acc_mps2, descent_t_us)

    def breach(
        self, name: str, pos_enu_m: Sequence[float], vel_enu_mps: Sequence[float], t_us: int
    ) -> str | None:
        """Why the vehicle must stop flying the formation (it is outside the fence), or None."""
        floor_m = float(self._fence.min_m[2])
        self._above_floor = self._above_floor or float(pos_enu_m[2]) > floor_m + FLOOR_ARMING_M
        floor = self._above_floor and t_us < self._descent_t_us
        status = check_geofence(self._fence, pos_enu_m, vel_enu_mps, max_decel_mps2=self._decel, floor=floor)
        return status.reason(name) if status.outside else None
