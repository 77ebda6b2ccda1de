"""The simulated vehicles are independent of their clients: nobody silences, locks out or
reconfigures another's vehicle, and nothing a client does stops the process.

Each case is what issue 12 found: one REQUEST_DATA_STREAM(stop) from a second client stopped
LOCAL_POSITION_NED to the GCS's link; strange UDP peers held every slot for ever; 60 connections
under a 64-descriptor limit ended the process (``EMFILE``); ``PARAM_SET VEH_MASS_KG=1e-5`` from any
connection was applied to every vehicle; MAVLink 1 commands were obeyed.
"""

from __future__ import annotations

import os
import resource
import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest

from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID, PARAM_MASS_KG
from sitl.transport import MAX_TCP_CLIENTS, MAX_UDP_PEERS, UDP_PEER_TIMEOUT_S
from tests.integration.sitl.conftest import (
    LOCALHOST,
    command,
    read_param,
    tcp_client,
    udp_listener,
    wait_for,
)

pytestmark = pytest.mark.integration

_LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def _count(link: Any, message_type: str, seconds: float) -> int:
    """How many ``message_type`` arrive on ``link`` in ``seconds`` of wall time."""
    deadline = time.monotonic() + seconds
    count = 0
    while (remaining := deadline - time.monotonic()) > 0:
        message = link.recv_match(type=message_type, blocking=True, timeout=remaining)
        count += message is not None
    return count


def _drain(link: Any) -> None:
    while link.recv_match(blocking=False) is not None:
        pass


def test_one_clients_stream_requests_do_not_change_anothers_streams(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=1.0)
    gcs, stranger = tcp_client(running, 0), tcp_client(running, 0)
    stranger.mav.request_data_stream_send(1, 1, 0, 0, 0)  # MAV_DATA_STREAM_ALL, stop
    command(stranger, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1)
    ack = command(
        stranger, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    )
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert wait_for(stranger, "MESSAGE_INTERVAL").interval_us == -1
    _drain(gcs)
    _drain(stranger)
    assert _count(gcs, "LOCAL_POSITION_NED", 1.0) >= 40  # 50 Hz of simulated time at speed-up 1
    assert _count(stranger, "LOCAL_POSITION_NED", 0.5) == 0
    command(gcs, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, _LOCAL_POSITION_NED)
    assert wait_for(gcs, "MESSAGE_INTERVAL").interval_us == 20_000
    gcs.close()
    stranger.close()


class _Clock:
    """The wall clock, with a jump the test can add (to expire UDP peers without waiting)."""

    def __init__(self) -> None:
        self.jump_s = 0.0

    def __call__(self) -> float:
        return time.monotonic() + self.jump_s


def test_udp_peers_expire_so_that_strangers_cannot_lock_new_clients_out(sitl_factory: Any) -> None:
    target, target_port = udp_listener()
    clock = _Clock()
    running = sitl_factory(1, udp_targets={0: target_port}, speedup=float("inf"), wall_s=clock)
    running.close_with(target)
    wait_for(target, "HEARTBEAT")
    vehicle = target.last_address or next(iter(target.clients))  # where the vehicle sends from
    strangers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(MAX_UDP_PEERS)]
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mavlink.MAVLink(None, 200, 190))
    transport = running.sim.transports[0]
    for stranger in strangers:
        stranger.sendto(heartbeat, vehicle)
    deadline = time.monotonic() + 5.0
    while transport.udp_peer_count < MAX_UDP_PEERS and time.monotonic() < deadline:
        time.sleep(0.01)
    assert transport.udp_peer_count == MAX_UDP_PEERS
    newcomer = mavutil.mavlink_connection(
        f"udpout:{vehicle[0]}:{vehicle[1]}", source_system=GCS_SYSTEM_ID, source_component=GCS_COMPONENT_ID
    )
    newcomer.mav.heartbeat_send(6, 8, 0, 0, 4)
    while transport.refused_datagrams == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert transport.refused_datagrams >= 1  # every slot is held by a peer heard from just now
    clock.jump_s = UDP_PEER_TIMEOUT_S + 1.0  # the strangers fall silent for longer than the timeout
    newcomer.mav.heartbeat_send(6, 8, 0, 0, 4)
    wait_for(newcomer, "LOCAL_POSITION_NED", timeout_s=5.0)
    assert transport.udp_peer_count == 1
    assert wait_for(target, "HEARTBEAT")  # the configured target is never expired
    for sock in strangers:
        sock.close()
    newcomer.close()
    target.close()


def test_connections_beyond_the_limit_are_closed_and_the_clients_served_on(sitl_factory: Any) -> None:
    running = sitl_factory(2, speedup=5.0)
    served = [tcp_client(running, 0) for _ in range(MAX_TCP_CLIENTS)]
    extra = socket.create_connection((LOCALHOST, running.tcp_port(0)), timeout=5.0)
    assert extra.recv(1) == b""  # closed at once
    assert running.sim.transports[0].refused_connections == 1
    for link in served:
        assert read_param(link, 1, PARAM_MASS_KG) > 0.0
        link.close()
    extra.close()


@pytest.fixture
def few_descriptors() -> Iterator[None]:
    """This process's descriptor limit lowered to a handful above what it has open."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    yield
    resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_running_out_of_descriptors_pauses_accepting_and_stops_nothing(
    sitl_factory: Any, few_descriptors: None
) -> None:
    running = sitl_factory(2, speedup=5.0)
    gcs = tcp_client(running, 1)
    _soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    clients = [socket.socket(socket.AF_INET, socket.SOCK_STREAM) for _ in range(4)]
    try:
        # Every descriptor the process may open is open: the simulator cannot accept these.
        resource.setrlimit(resource.RLIMIT_NOFILE, (len(os.listdir("/proc/self/fd")), hard))
        for client in clients:
            client.connect((LOCALHOST, running.tcp_port(0)))
        deadline = time.monotonic() + 5.0
        while running.sim.transports[0].accept_failures == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        for client in clients:
            client.close()
        resource.setrlimit(resource.RLIMIT_NOFILE, (_soft, hard))
    assert running.sim.transports[0].accept_failures >= 1
    assert running.serving()
    assert read_param(gcs, 2, PARAM_MASS_KG) > 0.0
    late = tcp_client(running, 0)  # accepting resumes after the pause
    assert read_param(late, 1, PARAM_MASS_KG) > 0.0
    late.close()
    gcs.close()


def test_a_parameter_set_cannot_reconfigure_a_fleet(sitl_factory: Any) -> None:
    running = sitl_factory(2, speedup=5.0)
    links = [tcp_client(running, index) for index in range(2)]
    masses = [read_param(link, index + 1, PARAM_MASS_KG) for index, link in enumerate(links)]
    links[0].mav.param_set_send(1, 1, PARAM_MASS_KG.encode(), 1e-5, mavlink.MAV_PARAM_TYPE_REAL32)
    wait_for(links[0], "STATUSTEXT", lambda m: "shared by 2 vehicles" in m.text)
    links[0].mav.param_set_send(1, 1, PARAM_MASS_KG.encode(), masses[0] * 1.1, mavlink.MAV_PARAM_TYPE_REAL32)
    echoed = wait_for(links[0], "PARAM_VALUE", lambda m: m.param_id == PARAM_MASS_KG)
    assert echoed.param_value == pytest.approx(masses[0])
    assert [read_param(link, index + 1, PARAM_MASS_KG) for index, link in enumerate(links)] == masses
    assert running.counters(0).rejected_params == 2
    for link in links:
        link.close()


def test_a_lone_vehicle_refuses_parameters_outside_their_physical_range(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=5.0)
    link = tcp_client(running, 0)
    for name, value in [(PARAM_MASS_KG, 1e-5), ("VEH_JX", 1e-9), ("ATT_K1", 1e6), ("AP_OUTER_HZ", 1e-30)]:
        before = read_param(link, 1, name)
        link.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
        assert wait_for(link, "PARAM_VALUE", lambda m, n=name: m.param_id == n).param_value == before
    link.mav.param_set_send(1, 1, PARAM_MASS_KG.encode(), 0.3, mavlink.MAV_PARAM_TYPE_REAL32)
    assert read_param(link, 1, PARAM_MASS_KG) == pytest.approx(0.3)
    link.close()


def _mavlink1(message: Any) -> bytes:
    sender = mavlink.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    sender.WIRE_PROTOCOL_VERSION = "1.0"
    return bytes(message.pack(sender, force_mavlink1=True))


def test_mavlink1_reads_but_does_not_command(sitl_factory: Any) -> None:
    running = sitl_factory(1, speedup=5.0)
    link = tcp_client(running, 0)
    arm = mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )
    link.write(_mavlink1(arm))
    ack = wait_for(link, "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    wait_for(link, "STATUSTEXT", lambda m: "MAVLink 1 is read-only" in m.text)
    assert not running.sim.fleet.telemetry().armed[0]
    link.write(_mavlink1(mavlink.MAVLink_param_request_read_message(1, 1, PARAM_MASS_KG.encode(), -1)))
    assert wait_for(link, "PARAM_VALUE", lambda m: m.param_id == PARAM_MASS_KG).param_value > 0.0
    assert running.counters(0).refused_mavlink1 == 1
    link.close()
