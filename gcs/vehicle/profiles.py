"""What differs between autopilots, in one place: modes, thrust semantics, parameters, failsafes.

The GCS flies every vehicle the same way (SET_ATTITUDE_TARGET: attitude quaternion and collective
thrust, once per control period); the autopilots differ in what that message means and in how a
vehicle is made to follow it:

- **ArduPilot Copter**: GUIDED (custom mode 4). SET_ATTITUDE_TARGET thrust is a *climb rate*
  (0.5 holds altitude) unless ``GUID_OPTIONS`` bit 3 is set; then it is normalised thrust. With
  ``ATC_ANGLE_BOOST`` on, the autopilot divides the thrust by the tilt's cosine on top of ours,
  so the profile sends thrust times that cosine. ``MOT_THST_HOVER`` (learnt in flight) is the
  hover thrust, checked against the mission's vehicle model. ``FS_GCS_ENABLE`` decides what
  happens when the GCS dies. A refused arm comes back as MAV_RESULT_FAILED with the reason in a
  STATUSTEXT.
- **The built-in SITL**: ArduPilot's mode numbers, thrust always normalised, no angle boost;
  its local frame is the mission frame by construction and, in lockstep, its clock is the swarm
  clock.
- **PX4**: OFFBOARD (main mode 6), entered only while setpoints already stream (above 2 Hz, for
  about a second); thrust normalised; ``COM_OF_LOSS_T`` is the setpoint-loss timeout and
  ``COM_OBL_RC_ACT`` what follows. Written from PX4's documentation; no PX4 binary was flown.

A profile is chosen from HEARTBEAT's autopilot field and AUTOPILOT_VERSION (which tells the
built-in SITL from ArduPilot: both say ARDUPILOTMEGA), unless the mission names it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import CopterMode

# PX4's custom_mode packs the main mode in bits 16-23 and the sub mode in bits 24-31.
_PX4_MAIN_MANUAL, _PX4_MAIN_ALTCTL, _PX4_MAIN_POSCTL, _PX4_MAIN_AUTO = 1, 2, 3, 4
_PX4_MAIN_ACRO, _PX4_MAIN_OFFBOARD, _PX4_MAIN_STABILIZED = 5, 6, 7
_PX4_AUTO_LOITER, _PX4_AUTO_RTL, _PX4_AUTO_LAND = 3, 5, 6
_PX4_MAIN_NAMES = {
    _PX4_MAIN_MANUAL: "MANUAL",
    _PX4_MAIN_ALTCTL: "ALTCTL",
    _PX4_MAIN_POSCTL: "POSCTL",
    _PX4_MAIN_AUTO: "AUTO",
    _PX4_MAIN_ACRO: "ACRO",
    _PX4_MAIN_OFFBOARD: "OFFBOARD",
    _PX4_MAIN_STABILIZED: "STABILIZED",
}
_PX4_AUTO_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW"}

# ArduPilot Copter's mode names (the numbers HEARTBEAT custom_mode carries), for messages.
_ARDUCOPTER_MODES = mavlink.enums.get("COPTER_MODE", {})

GUID_OPTIONS_THRUST = 8  # GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is thrust, not climb rate
_FS_GCS_VALUES = {"rtl": 1.0, "land": 5.0}  # ArduPilot FS_GCS_ENABLE: 1 RTL, 5 Land
HOVER_TOLERANCE = 0.25  # relative mismatch of MOT_THST_HOVER and the mission's m g / T_max refused
_GRAVITY_MPS2 = 9.81  # the value the control core and the mission checks use


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's HEARTBEAT custom_mode of a main and sub mode."""
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class ParamCheck:
    """A parameter an autopilot must have for the GCS to fly it, and what to set when allowed.

    Attributes:
        name: the parameter.
        accepts: whether a value is right.
        wanted: the value the GCS sets when the mission allows it (``autopilot.configure``).
        why: what goes wrong otherwise (for the refusal).
    """

    name: str
    accepts: Callable[[float], bool]
    wanted: float
    why: str


@dataclass(frozen=True)
class AutopilotProfile:
    """How to fly one kind of autopilot (see the module docstring).

    Attributes:
        kind: ``ardupilot``, ``px4`` or ``builtin_sitl``.
        offboard_mode: the HEARTBEAT custom_mode in which the vehicle follows our setpoints.
        land_mode: the custom_mode that lands it.
        stream_before_offboard_s: setpoints must stream this long before the mode switch (PX4).
        local_frame_is_mission_frame: LOCAL_POSITION_NED is in the mission frame already (the
            built-in SITL); otherwise it is relative to the vehicle's own EKF origin.
        max_message_rate_hz: fastest stream the autopilot accepts (ArduPilot refuses > 50 Hz).
        hover_param: the hover-thrust parameter checked against the vehicle model.
        estimator_message: the message whose flags say the estimator has an absolute horizontal
            position (bit 16 in both ArduPilot's EKF_STATUS_REPORT and PX4's ESTIMATOR_STATUS);
            readiness waits for it. ArduPilot passes its pre-arm checks in STABILIZE about 20 s
            before GUIDED can arm ("Arm: Need Position Estimate" until its EKF uses GPS).
    """

    kind: str
    offboard_mode: int
    land_mode: int
    stream_before_offboard_s: float = 0.0
    local_frame_is_mission_frame: bool = False
    max_message_rate_hz: float = math.inf
    hover_param: str | None = None
    estimator_message: str | None = None

    def mode_name(self, custom_mode: int | None) -> str:
        """The name of a HEARTBEAT custom_mode in this autopilot's terms."""
        if custom_mode is None:
            return "unknown"
        if self.kind == "px4":
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            name = _PX4_MAIN_NAMES.get(main, f"main mode {main}")
            return f"{name}.{_PX4_AUTO_NAMES.get(sub, sub)}" if main == _PX4_MAIN_AUTO else name
        entry = _ARDUCOPTER_MODES.get(custom_mode)
        return entry.name.removeprefix("COPTER_MODE_") if entry is not None else f"mode {custom_mode}"

    def set_mode_params(self, custom_mode: int) -> tuple[float, ...]:
        """MAV_CMD_DO_SET_MODE parameters that select ``custom_mode``."""
        flag = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if self.kind == "px4":
            return (flag, float((custom_mode >> 16) & 0xFF), float((custom_mode >> 24) & 0xFF))
        return (flag, float(custom_mode))

    def param_checks(self, gcs_failsafe: str) -> tuple[ParamCheck, ...]:
        """The parameters this autopilot needs set for the GCS to fly it as the mission says."""
        if self.kind != "ardupilot":
            return ()
        checks = [
            ParamCheck(
                "GUID_OPTIONS",
                lambda v: int(v) & GUID_OPTIONS_THRUST != 0,
                GUID_OPTIONS_THRUST,
                "without bit 3 (value 8) ArduPilot reads SET_ATTITUDE_TARGET thrust as a climb rate",
            )
        ]
        wanted = _FS_GCS_VALUES.get(gcs_failsafe)
        if wanted is not None:
            checks.append(
                ParamCheck(
                    "FS_GCS_ENABLE",
                    lambda v, w=wanted: v == w,
                    wanted,
                    f"the mission asks the vehicle to {gcs_failsafe.upper()} when the GCS goes silent",
                )
            )
        return tuple(checks)

    def thrust_factor(self, angle_boost: bool, roll_rad: float, pitch_rad: float) -> float:
        """What to multiply our collective thrust by so that the autopilot produces it.

        ArduPilot's angle boost divides the demanded throttle by cos(roll)·cos(pitch) (capped); our
        thrust is already the thrust along the tilted axis, so it is pre-multiplied by the same.
        """
        if not angle_boost:
            return 1.0
        return max(math.cos(roll_rad) * math.cos(pitch_rad), 0.5)


ARDUPILOT = AutopilotProfile(
    kind="ardupilot",
    offboard_mode=int(CopterMode.GUIDED),
    land_mode=int(CopterMode.LAND),
    max_message_rate_hz=50.0,
    hover_param="MOT_THST_HOVER",
    estimator_message="EKF_STATUS_REPORT",
)
BUILTIN_SITL = AutopilotProfile(
    kind="builtin_sitl",
    offboard_mode=int(CopterMode.GUIDED),
    land_mode=int(CopterMode.LAND),
    local_frame_is_mission_frame=True,
)
PX4 = AutopilotProfile(
    kind="px4",
    offboard_mode=px4_custom_mode(_PX4_MAIN_OFFBOARD),
    land_mode=px4_custom_mode(_PX4_MAIN_AUTO, _PX4_AUTO_LAND),
    stream_before_offboard_s=1.0,
    estimator_message="ESTIMATOR_STATUS",
)
PROFILES = {profile.kind: profile for profile in (ARDUPILOT, BUILTIN_SITL, PX4)}


def detect_profile(autopilot: int, is_builtin_sitl: bool) -> AutopilotProfile | None:
    """The profile of a vehicle from its HEARTBEAT autopilot field (None: not one we fly)."""
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return PX4
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return BUILTIN_SITL if is_builtin_sitl else ARDUPILOT
    return None


def hover_mismatch(hover_param_value: float, mass_kg: float, max_thrust_n: float) -> float:
    """Relative difference between the autopilot's hover thrust and the mission's m·g/T_max."""
    expected = mass_kg * _GRAVITY_MPS2 / max_thrust_n
    return abs(hover_param_value - expected) / expected
