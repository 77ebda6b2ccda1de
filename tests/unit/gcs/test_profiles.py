"""Autopilot profiles: modes, thrust semantics, parameter checks (gcs.vehicle.profiles)."""

from __future__ import annotations

import math

import pytest

from gcs.vehicle.profiles import (
    ARDUPILOT,
    BUILTIN_SITL,
    PX4,
    detect_profile,
    hover_mismatch,
    px4_custom_mode,
)
from protocols.mavlink_dialect import mavlink


def test_profiles_are_detected_from_the_heartbeat_and_the_version() -> None:
    assert detect_profile(mavlink.MAV_AUTOPILOT_PX4, False) is PX4
    assert detect_profile(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, False) is ARDUPILOT
    assert detect_profile(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, True) is BUILTIN_SITL
    assert detect_profile(mavlink.MAV_AUTOPILOT_GENERIC, False) is None


def test_px4_modes_pack_main_and_sub_mode_as_px4_does() -> None:
    # PX4's custom_mode: main mode in bits 16-23, sub mode in bits 24-31 (px4_custom_mode.h).
    assert PX4.offboard_mode == 6 << 16
    assert PX4.land_mode == (4 << 16) | (6 << 24)
    assert PX4.mode_name(PX4.offboard_mode) == "OFFBOARD"
    assert PX4.mode_name(PX4.land_mode) == "AUTO.LAND"
    assert PX4.mode_name(px4_custom_mode(3)) == "POSCTL"
    # MAV_CMD_DO_SET_MODE takes the main and sub modes as params 2 and 3.
    assert PX4.set_mode_params(PX4.land_mode) == (float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), 4.0, 6.0)
    assert PX4.stream_before_offboard_s >= 1.0


def test_ardupilot_modes_are_named_in_copter_terms() -> None:
    assert ARDUPILOT.mode_name(4) == "GUIDED"
    assert ARDUPILOT.mode_name(5) == "LOITER"
    assert ARDUPILOT.mode_name(None) == "unknown"
    assert ARDUPILOT.set_mode_params(9) == (float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), 9.0)


def test_ardupilot_needs_thrust_as_thrust_and_the_missions_gcs_failsafe() -> None:
    checks = {c.name: c for c in ARDUPILOT.param_checks("land")}
    assert set(checks) == {"GUID_OPTIONS", "FS_GCS_ENABLE"}
    assert not checks["GUID_OPTIONS"].accepts(0) and checks["GUID_OPTIONS"].accepts(8 | 1)
    assert checks["FS_GCS_ENABLE"].wanted == 5.0  # Land
    assert {c.name for c in ARDUPILOT.param_checks("keep")} == {"GUID_OPTIONS"}
    assert {c.name: c.wanted for c in ARDUPILOT.param_checks("rtl")}["FS_GCS_ENABLE"] == 1.0
    assert BUILTIN_SITL.param_checks("land") == ()


def test_angle_boost_is_cancelled_by_the_tilts_cosine() -> None:
    assert ARDUPILOT.thrust_factor(False, 0.3, 0.2) == 1.0
    assert ARDUPILOT.thrust_factor(True, 0.3, 0.2) == pytest.approx(math.cos(0.3) * math.cos(0.2))
    assert ARDUPILOT.thrust_factor(True, 1.5, 1.5) == 0.5  # never below ArduPilot's own cap


def test_hover_thrust_is_compared_with_the_vehicle_model() -> None:
    # ArduCopter SITL quad: 3 kg, hovering at 0.36 normalised thrust -> about 81.75 N maximum.
    assert hover_mismatch(0.36, 3.0, 3.0 * 9.81 / 0.36) == pytest.approx(0.0)
    assert hover_mismatch(0.39, 3.0, 81.0) == pytest.approx(
        abs(0.39 - 3.0 * 9.81 / 81.0) / (3.0 * 9.81 / 81.0)
    )
    assert hover_mismatch(0.36, 3.0, 40.0) > 0.25
