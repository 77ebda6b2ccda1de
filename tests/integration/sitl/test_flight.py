"""A GCS flies vehicles 1 and 3 of a 4-vehicle SITL over TCP and UDP, and loses its setpoints."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from protocols import frames
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import PARAM_MASS_KG, PARAM_MAX_THRUST_N, CopterMode
from protocols.world import World
from tests.integration.sitl.conftest import (
    arm_guided,
    command_take_off,
    newest,
    read_param,
    take_off,
    tcp_client,
    udp_listener,
    wait_for,
    wait_for_altitude,
)

pytestmark = pytest.mark.integration

_IGNORE_RATES = 0b0000_0111
_GRAVITY = 9.81


def _hover_thrust(connection: Any, target: int, tilt_rad: float) -> float:
    """Normalised thrust that holds altitude at a tilt, from the vehicle's own parameters."""
    mass_kg = read_param(connection, target, PARAM_MASS_KG)
    max_thrust_n = read_param(connection, target, PARAM_MAX_THRUST_N)
    return mass_kg * _GRAVITY / (max_thrust_n * math.cos(tilt_rad))


def _send_setpoint(
    connection: Any, target: int, time_boot_ms: int, euler_ned_rad: Any, thrust: float
) -> None:
    q = frames.quaternion_from_euler(np.asarray(euler_ned_rad, dtype=float)).tolist()
    connection.mav.set_attitude_target_send(time_boot_ms, target, 1, _IGNORE_RATES, q, 0.0, 0.0, 0.0, thrust)


def test_two_vehicles_over_tcp_and_udp_take_off_and_pitch_north(sitl_factory: Any) -> None:
    v3_link, v3_port = udp_listener()
    # Facing north (the paper's ψ = 90°), so that yaw 0 on the wire needs no turn.
    world = World(initial_yaw_deg=[90.0] * 4)
    running = sitl_factory(4, udp_targets={2: v3_port}, grace_s=10.0, speedup=20.0, world=world)
    running.close_with(v3_link)
    v1_link = tcp_client(running, 0)
    heartbeat_1 = wait_for(v1_link, "HEARTBEAT")
    heartbeat_3 = wait_for(v3_link, "HEARTBEAT")
    assert (heartbeat_1.get_srcSystem(), heartbeat_3.get_srcSystem()) == (1, 3)
    assert heartbeat_1.type == mavlink.MAV_TYPE_QUADROTOR
    assert heartbeat_1.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    links = {1: v1_link, 3: v3_link}
    for sysid, link in links.items():
        arm_guided(link, sysid)
        heartbeat = wait_for(link, "HEARTBEAT", lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert heartbeat.custom_mode == CopterMode.GUIDED
    # Both take-offs are commanded before either climb is waited for: a link left unread for a
    # whole climb (at 20x real time) fills its UDP receive buffer, and the kernel drops the ACK.
    for sysid, link in links.items():
        command_take_off(link, sysid, 5.0)
    for link in links.values():
        wait_for_altitude(link, 5.0)
    for link in links.values():  # hovering, not still climbing: a climb left over is not the tilt's
        wait_for(link, "LOCAL_POSITION_NED", lambda m: abs(-m.z - 5.0) < 0.1 and abs(m.vz) < 0.05)

    pitch_rad = math.radians(-5.0)
    thrust = {sysid: _hover_thrust(link, sysid, pitch_rad) for sysid, link in links.items()}
    start: dict[int, Any] = {}
    last: dict[int, Any] = {}
    last_ms = dict.fromkeys(links, -1)
    # 1.5 s of simulated time under offboard control, judged by the vehicles' clocks: at 20x real
    # time a count of answered samples spans as much simulated time as the host is slow.
    while not start or any(last_ms[s] - start[s].time_boot_ms < 1500 for s in links):
        for sysid, link in links.items():
            position = newest(link, "LOCAL_POSITION_NED", last_ms[sysid])
            start.setdefault(sysid, position)
            last[sysid], last_ms[sysid] = position, position.time_boot_ms
            _send_setpoint(link, sysid, position.time_boot_ms, [0.0, pitch_rad, 0.0], thrust[sysid])
    for sysid in links:
        north = last[sysid].x - start[sysid].x
        east = last[sysid].y - start[sysid].y
        climb = start[sysid].z - last[sysid].z
        assert north > 0.3, f"vehicle {sysid} moved {north:.2f} m north under −5° pitch"
        assert abs(east) < 0.2 * north, f"vehicle {sysid} drifted {east:.2f} m east"
        assert abs(climb) < 0.5, f"vehicle {sysid} changed altitude by {climb:.2f} m"


def test_setpoint_loss_holds_position_then_lands(sitl_factory: Any) -> None:
    running = sitl_factory(1, grace_s=0.05, speedup=20.0)
    link = tcp_client(running, 0)
    arm_guided(link, 1)
    take_off(link, 1, 5.0)
    thrust = _hover_thrust(link, 1, 0.0)
    last_ms = -1
    for _ in range(10):
        position = newest(link, "LOCAL_POSITION_NED", last_ms)
        last_ms = position.time_boot_ms
        _send_setpoint(link, 1, last_ms, [0.0, 0.0, 0.0], thrust)
    wait_for(link, "STATUSTEXT", lambda m: "failsafe" in m.text.lower())
    held = newest(link, "LOCAL_POSITION_NED", last_ms)
    # Holding until the switch to LAND: the vehicle stays where it lost its setpoints.
    drift_m = [0.0]

    def record_until_land(message: Any) -> bool:
        if message.get_type() == "LOCAL_POSITION_NED":
            drift_m.append(math.dist((held.x, held.y, held.z), (message.x, message.y, message.z)))
            return False
        return message.custom_mode == CopterMode.LAND

    heartbeat = wait_for(link, ["LOCAL_POSITION_NED", "HEARTBEAT"], record_until_land)
    assert heartbeat.system_status == mavlink.MAV_STATE_CRITICAL
    assert len(drift_m) > 100, "the hold before landing was too short to judge"
    assert max(drift_m) < 0.5, f"drifted {max(drift_m):.2f} m while holding"
    wait_for(
        link,
        "EXTENDED_SYS_STATE",
        lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
        timeout_s=60,
    )
