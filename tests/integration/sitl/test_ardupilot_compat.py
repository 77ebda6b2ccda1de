"""What a ground station relies on from ArduPilot, over TCP/UDP with pymavlink: NaN command
parameters, MOT_THST_HOVER, the EKF origin and the home, the pre-arm health bit, and the
AUTOPILOT_VERSION that tells our SITL from ArduCopter."""

from __future__ import annotations

import math
from typing import Any

import pymap3d
import pytest

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import (
    PARAM_HOVER_THRUST,
    PARAM_MASS_KG,
    PARAM_MAX_THRUST_N,
    SITL_PRODUCT_ID,
    SITL_VENDOR_ID,
)
from protocols.world import Home, World
from tests.integration.sitl.conftest import (
    arm_guided,
    command,
    read_param,
    running_simulator,
    tcp_client,
    udp_listener,
    wait_for,
    wait_for_altitude,
)

pytestmark = pytest.mark.integration

_NAN = math.nan
_HOME = Home(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
_STARTS = [(3.0, -4.0, 0.0), (-60.0, 25.5, 0.0)]  # ENU metres from the world's home
_WORLD = World(home=_HOME, initial_positions_m=_STARTS)


def test_nan_yaw_takeoff_and_land_are_accepted_and_the_vehicle_lands(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=20.0)
    link = tcp_client(running, 0)
    arm_guided(link, 1)
    # MAVSDK's takeoff: NaN in every parameter but the altitude.
    ack = command(link, 1, mavlink.MAV_CMD_NAV_TAKEOFF, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN, 3.0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    wait_for_altitude(link, 3.0)
    # QGroundControl's land: yaw NaN ("keep the current heading"), the rest 0.
    ack = command(link, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, _NAN)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    on_ground = mavlink.MAV_LANDED_STATE_ON_GROUND
    wait_for(link, "EXTENDED_SYS_STATE", lambda m: m.landed_state == on_ground, timeout_s=60)
    wait_for(link, "HEARTBEAT", lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    link.close()


def test_an_infinite_yaw_is_denied_naming_the_parameter(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=5.0)
    link = tcp_client(running, 0)
    ack = command(link, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.inf)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    wait_for(link, "STATUSTEXT", lambda m: m.text == "land: param4 yaw must be finite or NaN")
    link.close()


def test_mot_thst_hover_is_the_normalised_thrust_that_carries_the_weight(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=5.0)
    link = tcp_client(running, 0)
    hover = read_param(link, 1, PARAM_HOVER_THRUST)
    weight_n = read_param(link, 1, PARAM_MASS_KG) * read_param(link, 1, "VEH_GRAVITY")
    assert hover == pytest.approx(weight_n / read_param(link, 1, PARAM_MAX_THRUST_N), rel=1e-6)
    assert 0.0 < hover < 1.0
    # Listed with the others, and read-only.
    link.mav.param_request_list_send(1, 1)
    listed = wait_for(link, "PARAM_VALUE", lambda m: m.param_id == PARAM_HOVER_THRUST)
    assert listed.param_index == listed.param_count - 1
    link.mav.param_set_send(1, 1, PARAM_HOVER_THRUST.encode(), 0.5, mavlink.MAV_PARAM_TYPE_REAL32)
    wait_for(link, "STATUSTEXT", lambda m: "read-only" in m.text)
    assert read_param(link, 1, PARAM_HOVER_THRUST) == hover
    link.close()


def _expected_home(start_enu_m: tuple[float, float, float]) -> tuple[float, float, float]:
    """The start point in WGS84 (lat, lon in 1e-7 degrees; alt in mm) by pymap3d, an independent
    reference for ``protocols.frames``."""
    lat, lon, alt = pymap3d.enu2geodetic(*start_enu_m, _HOME.lat_deg, _HOME.lon_deg, _HOME.alt_m)
    return float(lat) * 1e7, float(lon) * 1e7, float(alt) * 1e3


def _check_home(home: Any, start_enu_m: tuple[float, float, float]) -> None:
    lat_e7, lon_e7, alt_mm = _expected_home(start_enu_m)
    assert home.latitude == pytest.approx(lat_e7, abs=1)
    assert home.longitude == pytest.approx(lon_e7, abs=1)
    assert home.altitude == pytest.approx(alt_mm, abs=1)
    east, north, up = start_enu_m
    assert (home.x, home.y, home.z) == pytest.approx((north, east, -up))


def _check_origin(origin: Any) -> None:
    expected = (round(_HOME.lat_deg * 1e7), round(_HOME.lon_deg * 1e7), round(_HOME.alt_m * 1000))
    assert (origin.latitude, origin.longitude, origin.altitude) == expected


def test_origin_and_home_on_request_are_the_world_home_and_each_start_point(sitl_factory: Any) -> None:
    running = sitl_factory(2, speedup=20.0, world=_WORLD)
    for index, start in enumerate(_STARTS):
        link, sysid = tcp_client(running, index), index + 1
        ack = command(link, sysid, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        _check_origin(wait_for(link, "GPS_GLOBAL_ORIGIN"))
        for request in (
            (mavlink.MAV_CMD_GET_HOME_POSITION,),
            (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION),
        ):
            assert command(link, sysid, *request).result == mavlink.MAV_RESULT_ACCEPTED
            _check_home(wait_for(link, "HOME_POSITION"), start)
        link.close()


def test_origin_and_home_are_sent_once_when_the_vehicle_is_ready() -> None:
    listener, port = udp_listener()
    world = World(home=_HOME, initial_positions_m=_STARTS[:1])
    try:
        with running_simulator(1, udp_targets={0: port}, speedup=20.0, world=world):
            first: dict[str, Any] = {}
            while len(first) < 2:
                message = wait_for(listener, ["GPS_GLOBAL_ORIGIN", "HOME_POSITION"])
                first.setdefault(message.get_type(), message)
            assert first["GPS_GLOBAL_ORIGIN"].time_usec == first["HOME_POSITION"].time_usec == 0
            _check_origin(first["GPS_GLOBAL_ORIGIN"])
            _check_home(first["HOME_POSITION"], _STARTS[0])

            # Not again (it is not streamed): three simulated seconds of telemetry without one.
            def origin_or_3_s(message: Any) -> bool:
                return message.get_type() == "GPS_GLOBAL_ORIGIN" or message.time_boot_ms > 3000

            later = wait_for(listener, ["GPS_GLOBAL_ORIGIN", "LOCAL_POSITION_NED"], origin_or_3_s)
            assert later.get_type() == "LOCAL_POSITION_NED"
    finally:
        listener.close()


def test_prearm_check_is_present_enabled_and_healthy_while_the_vehicle_can_arm(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=20.0)
    link = tcp_client(running, 0)
    prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert prearm == 0x10000000
    for armed in (False, True):
        status = wait_for(link, "SYS_STATUS")
        assert status.onboard_control_sensors_present & prearm
        assert status.onboard_control_sensors_enabled & prearm
        assert status.onboard_control_sensors_health & prearm, f"armed={armed}"
        if not armed:
            arm_guided(link, 1)
    link.close()


@pytest.mark.parametrize(
    "request_command",
    [
        (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
        (mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1),
    ],
    ids=["request message 148", "request capabilities"],
)
def test_autopilot_version_tells_the_sitl_from_ardupilot(
    sitl_factory: Any, request_command: tuple[int, int]
) -> None:
    running = sitl_factory(2, speedup=5.0)
    for index in range(2):
        link = tcp_client(running, index)
        ack = command(link, index + 1, *request_command)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        version = wait_for(link, "AUTOPILOT_VERSION")
        assert (version.vendor_id, version.product_id) == (SITL_VENDOR_ID, SITL_PRODUCT_ID)
        assert version.uid == index + 1
        heartbeat = wait_for(link, "HEARTBEAT")
        assert heartbeat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA  # what ArduCopter says too
        link.close()
