"""The mission's geofence in flight: is a vehicle outside it, or will it be before it can stop?

The mission's ``safety.geofence`` is a box in the mission frame (ENU metres, ``min_m`` below
``max_m`` on every axis) that every start, waypoint and goal is checked to lie in before take-off.
In flight the GCS must also keep the vehicles in it: telemetry claiming 1e30 m once had the GCS
command full tilt for 22 s while the vehicle flew 284 m out of a ±20 m fence. Pure functions of
the vehicle's measured position and velocity, for the agent to call every control step:

- :func:`check_geofence` says whether the vehicle is **outside** the box now, or inside with a
  **breach ahead**: braking from here, after ``reaction_s`` at its present velocity, with the
  hold's smoothstep brake (:class:`gcs.core.braking.BrakingReference`, peak deceleration
  ``max_decel_mps2``) brings it to rest outside the box. Braking runs along the velocity, a straight
  segment, and the box is convex, so the rest point alone decides. ``floor=False`` leaves the
  box's floor out, for the take-off and the landing, when the vehicle is on or near the ground the
  floor stands on.
  A position or velocity that is not finite counts as outside.
- :func:`clamp_to_fence` moves a position setpoint (a leader's reference, a slot) into the box
  inset by a margin, so that nothing the GCS asks for lies outside.

The contract for the agent (it owns the reaction): at every flight step, with its measured state,
``status = check_geofence(fence, pos, vel, max_decel_mps2=reference_profile(mission).max_acc_mps2,
reaction_s=control period, floor=not landing)``; ``status.outside`` ends the flight with
``status.reason(name)`` and lands the vehicle; ``status.breach_ahead`` holds the swarm (the hold
brakes the reference at the same deceleration, so it stops where this check predicted), then
lands it. The check judges vehicles, not plans: ``swarm-gcs check`` holds the path's points inside
the fence but not a braking distance inside it (0.75 v²/a: 0.75 m at 1 m/s and 1 m/s²), nor the
followers' slots around them, so a path that runs that close to a face raises ``breach_ahead``
as it is flown.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

Vector3 = tuple[float, float, float]


class Box(Protocol):
    """A box in the mission frame: ``protocols.mission_models.Geofence`` is one."""

    @property
    def min_m(self) -> Sequence[float]: ...
    @property
    def max_m(self) -> Sequence[float]: ...


@dataclass(frozen=True)
class FenceStatus:
    """Where a vehicle is against the geofence (see :func:`check_geofence`).

    Attributes:
        outside: the position is outside the box now.
        breach_ahead: the position is inside, and braking from here would stop outside.
        margin_m: signed distance from the position to the box's nearest face (positive inside);
            outside, minus the largest excess over a face.
        face: the face ``margin_m`` is measured to, e.g. ``"x max"``.
        face_m: that face's coordinate, metres.
        stop_enu_m: where braking from here comes to rest (mission frame, ENU metres).
        stop_margin_m: the signed distance of ``stop_enu_m`` to the box, as ``margin_m``.
        stop_face: the face ``stop_margin_m`` is measured to.
    """

    outside: bool
    breach_ahead: bool
    margin_m: float
    face: str
    face_m: float
    stop_enu_m: Vector3
    stop_margin_m: float
    stop_face: str

    def reason(self, name: str) -> str | None:
        """One sentence naming the vehicle (e.g. ``"vehicle 2 (F1)"``), or None when all is well."""
        if self.outside and self.face == _UNKNOWN_FACE:
            return f"{name} has no finite position or velocity: it cannot be kept in the geofence"
        if self.outside:
            return f"{name} is {-self.margin_m:.2f} m outside the geofence ({self.face} {self.face_m:g} m)"
        if self.breach_ahead:
            return (
                f"{name} would stop {-self.stop_margin_m:.2f} m past the geofence's {self.stop_face} "
                "if it braked now"
            )
        return None


_UNKNOWN_FACE = "unknown"
_NOWHERE = (float("nan"),) * 3
_UNKNOWN = FenceStatus(
    True, False, float("-inf"), _UNKNOWN_FACE, float("nan"), _NOWHERE, float("-inf"), _UNKNOWN_FACE
)
"""A position or velocity that is not finite (the vehicle view drops such samples before this)."""


def _margin(
    low: Sequence[float], high: Sequence[float], point: Sequence[float], floor: bool
) -> tuple[float, str, float]:
    """Signed distance of ``point`` to the box (positive inside), the face it is measured to and
    that face's coordinate."""
    margin, face, face_m = high[0] - point[0], "x max", high[0]
    for distance, name, coordinate in (
        (point[0] - low[0], "x min", low[0]),
        (point[1] - low[1], "y min", low[1]),
        (high[1] - point[1], "y max", high[1]),
        (point[2] - low[2] if floor else math.inf, "z min", low[2]),
        (high[2] - point[2], "z max", high[2]),
    ):
        if distance < margin:
            margin, face, face_m = distance, name, coordinate
    return margin, face, face_m


def _stop_distance_s(speed_mps: float, max_decel_mps2: float) -> float:
    """Seconds of the present velocity that braking from it covers: the smoothstep brake of
    :class:`gcs.core.braking.BrakingReference` lasts ``1.5 |v| / a`` and stops half that times
    ``|v|`` on (tests/unit/gcs/test_geofence.py holds this to the class)."""
    if not max_decel_mps2 > 0.0:
        raise ValueError(f"max_decel_mps2 must be positive, not {max_decel_mps2}")
    return 0.75 * speed_mps / max_decel_mps2


def check_geofence(
    fence: Box,
    pos_enu_m: Sequence[float],
    vel_enu_mps: Sequence[float],
    *,
    max_decel_mps2: float,
    reaction_s: float = 0.0,
    floor: bool = True,
) -> FenceStatus:
    """Is the vehicle outside ``fence``, or inside but unable to stop inside it (module docstring)?

    Floats, not arrays: every agent calls it every control step, and the same check on numpy
    arrays with a :class:`~gcs.core.braking.BrakingReference` took 4-5 times as long (50 µs
    against 10-13 µs a call, side by side on this 2-core host under a load of 8: for 64 vehicles
    at 50 Hz, 16 % of a core against 3-4 %).

    Args:
        fence: the box (mission frame, ENU metres).
        pos_enu_m: the vehicle's measured position, mission frame.
        vel_enu_mps: its measured velocity.
        max_decel_mps2: the peak deceleration a brake from here would use (> 0).
        reaction_s: how long the vehicle flies on at its velocity before braking begins (the
            control period: the command that brakes goes out at the next step).
        floor: judge the box's floor too (False during take-off and landing).

    Raises:
        ValueError: ``max_decel_mps2`` is not positive.
    """
    low, high = tuple(map(float, fence.min_m)), tuple(map(float, fence.max_m))
    px, py, pz = map(float, pos_enu_m)
    vx, vy, vz = map(float, vel_enu_mps)
    ahead_s = max(reaction_s, 0.0) + _stop_distance_s(math.sqrt(vx * vx + vy * vy + vz * vz), max_decel_mps2)
    if not all(map(math.isfinite, (px, py, pz, vx, vy, vz, ahead_s))):
        return _UNKNOWN  # nothing says it is inside: it is held to be outside
    margin, face, face_m = _margin(low, high, (px, py, pz), floor)
    stop = (px + vx * ahead_s, py + vy * ahead_s, pz + vz * ahead_s)
    stop_margin, stop_face, _ = _margin(low, high, stop, floor)
    return FenceStatus(
        outside=margin < 0.0,
        breach_ahead=margin >= 0.0 and stop_margin < 0.0,
        margin_m=margin,
        face=face,
        face_m=face_m,
        stop_enu_m=stop,
        stop_margin_m=stop_margin,
        stop_face=stop_face,
    )


def clamp_to_fence(
    fence: Box, point_enu_m: Sequence[float], *, inset_m: float = 0.0, floor: bool = True
) -> Vector3:
    """``point_enu_m`` moved into ``fence`` shrunk by ``inset_m`` on every side (the point itself when
    it is in); an axis narrower than twice the inset clamps to its middle. ``floor=False`` leaves
    the height below the box's floor alone (a landing setpoint on the ground)."""
    low = np.asarray(fence.min_m, dtype=float) + inset_m
    high = np.asarray(fence.max_m, dtype=float) - inset_m
    middle = 0.5 * (np.asarray(fence.min_m, dtype=float) + np.asarray(fence.max_m, dtype=float))
    low, high = np.where(low <= high, low, middle), np.where(low <= high, high, middle)
    if not floor:
        low[2] = -np.inf
    clamped = np.clip(np.asarray(point_enu_m, dtype=float), low, high)
    return (float(clamped[0]), float(clamped[1]), float(clamped[2]))
