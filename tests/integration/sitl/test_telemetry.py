"""Telemetry contents over the wire: honest health after a crash, stream rates, COMMAND_INT."""

from __future__ import annotations

import itertools
from typing import Any

import pytest

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import FORCE_ARM_MAGIC, CopterMode
from protocols.world import Wind, World
from tests.integration.sitl.conftest import arm_guided, command, take_off, tcp_client, wait_for

pytestmark = pytest.mark.integration

_STREAM_POSITION = 6  # MAV_DATA_STREAM_POSITION


def test_a_crash_is_announced_and_reported_unhealthy(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=20.0)
    link = tcp_client(running, 0)
    healthy = wait_for(link, "SYS_STATUS")
    assert healthy.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    arm_guided(link, 1)
    take_off(link, 1, 5.0)
    ack = command(link, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_ARM_MAGIC)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    wait_for(link, "STATUSTEXT", lambda m: "crash" in m.text.lower())
    heartbeat = wait_for(link, "HEARTBEAT")
    assert heartbeat.system_status == mavlink.MAV_STATE_EMERGENCY
    assert not heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    status = wait_for(link, "SYS_STATUS")
    assert status.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_AHRS
    # A crashed vehicle cannot be armed again: its pre-arm check fails.
    assert status.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    link.close()


def _interval_us(link: Any, message_id: int) -> int:
    """MAV_CMD_GET_MESSAGE_INTERVAL; a round trip, so earlier requests have been acted on."""
    command(link, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, message_id)
    return int(wait_for(link, "MESSAGE_INTERVAL", lambda m: m.message_id == message_id).interval_us)


def test_request_data_stream_sets_the_rate_in_simulated_time(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=20.0)
    link = tcp_client(running, 0)
    position_id = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    link.mav.request_data_stream_send(1, 1, _STREAM_POSITION, 2, 1)
    assert _interval_us(link, position_id) == 500_000
    stamps = [wait_for(link, "LOCAL_POSITION_NED").time_boot_ms for _ in range(4)]
    assert [later - earlier for earlier, later in itertools.pairwise(stamps[1:])] == [500, 500]
    link.mav.request_data_stream_send(1, 1, _STREAM_POSITION, 0, 0)
    assert _interval_us(link, position_id) == -1
    for _ in range(2):  # two heartbeats (2 s simulated), and no position in between
        message = wait_for(link, ["LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "HEARTBEAT"])
        assert message.get_type() == "HEARTBEAT"
    link.close()


def test_command_int_takeoff_and_mode(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=20.0)
    link = tcp_client(running, 0)
    arm_guided(link, 1)
    link.mav.command_int_send(
        1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0, 3.0
    )
    ack = wait_for(link, "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_NAV_TAKEOFF)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    wait_for(link, "LOCAL_POSITION_NED", lambda m: abs(-m.z - 3.0) < 0.3)
    link.mav.command_int_send(
        1, 1, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    ack = wait_for(link, "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_NAV_LAND)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    wait_for(link, "HEARTBEAT", lambda m: m.custom_mode == CopterMode.LAND)
    link.close()


def test_wind_reports_where_the_wind_comes_from(sitl_factory: Any) -> None:
    # 2 m/s blowing towards the east (ENU +x) comes from the west: 270°.
    world = World(wind=Wind(constant_mps=(2.0, 0.0, 0.0)))
    running = sitl_factory(1, speedup=20.0, world=world)
    link = tcp_client(running, 0)
    wind = wait_for(link, "WIND")
    assert wind.direction == pytest.approx(270.0, abs=0.01)
    assert wind.speed == pytest.approx(2.0, rel=1e-6)
    assert wind.speed_z == pytest.approx(0.0, abs=1e-6)
    link.close()
