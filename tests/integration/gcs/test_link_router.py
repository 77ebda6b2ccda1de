"""The GCS link and router against a scripted vehicle over loopback TCP."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from gcs.vehicle.link import LinkClosedError, VehicleLink
from gcs.vehicle.router import CommandError, LinkTimeoutError, PendingCommand, Router, arm_command
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import PARAM_MASS_KG, CopterMode
from tests.integration.gcs.fake_vehicle import FakeVehicle

pytestmark = pytest.mark.integration


class FakeClock:
    """A clock the test advances by hand, for link-loss timing without sleeping."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


@pytest.fixture
def vehicle() -> Iterator[FakeVehicle]:
    fake = FakeVehicle(sysid=2, params={PARAM_MASS_KG: 0.26})
    yield fake
    fake.close()


@pytest.fixture
def logged(vehicle: FakeVehicle) -> Iterator[tuple[Router, list[mavlink.MAVLink_message]]]:
    sink: list[mavlink.MAVLink_message] = []
    link = VehicleLink(vehicle.connection, name="vehicle 2", sink=sink.append)
    vehicle.wait_connected()
    yield Router(link, target_system=2), sink
    link.close()


def test_heartbeat_tracks_mode_and_armed_state(
    vehicle: FakeVehicle, logged: tuple[Router, list[mavlink.MAVLink_message]]
) -> None:
    router, sink = logged
    vehicle.heartbeat(custom_mode=CopterMode.GUIDED, armed=True)
    router.wait_heartbeat(timeout_s=5.0)
    assert router.status.mode == CopterMode.GUIDED
    assert router.status.armed
    assert [m.get_type() for m in sink] == ["HEARTBEAT"]


def test_messages_from_other_systems_are_logged_but_not_dispatched(
    vehicle: FakeVehicle, logged: tuple[Router, list[mavlink.MAVLink_message]]
) -> None:
    router, sink = logged
    other = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    vehicle.send_raw(
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 9, 0, 3
        ).pack(other)
    )
    vehicle.heartbeat(custom_mode=CopterMode.LOITER)
    router.wait_heartbeat(timeout_s=5.0)
    assert router.status.mode == CopterMode.LOITER
    assert len(sink) == 2


def test_command_ack_accepted_and_refused(
    vehicle: FakeVehicle, logged: tuple[Router, list[mavlink.MAVLink_message]]
) -> None:
    router, _ = logged
    router.set_mode(CopterMode.GUIDED)
    vehicle.command_result = lambda _cmd: mavlink.MAV_RESULT_DENIED
    with pytest.raises(CommandError, match="vehicle 2 refused MAV_CMD_COMPONENT_ARM_DISARM: MAV_RESULT_DENI"):
        router.arm()
    sent = [m for m in vehicle.received if m.get_type() == "COMMAND_LONG"]
    assert [m.command for m in sent] == [mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
    assert sent[0].param2 == CopterMode.GUIDED


def test_command_is_retried_until_acknowledged(
    vehicle: FakeVehicle, logged: tuple[Router, list[mavlink.MAVLink_message]]
) -> None:
    router, _ = logged
    answers = iter([None, None, mavlink.MAV_RESULT_ACCEPTED])
    vehicle.command_result = lambda _cmd: next(answers)
    router.arm(timeout_s=0.2)
    confirmations = [m.confirmation for m in vehicle.received if m.get_type() == "COMMAND_LONG"]
    assert confirmations == [0, 1, 2]


def test_command_without_ack_times_out_naming_the_vehicle(
    vehicle: FakeVehicle, logged: tuple[Router, list[mavlink.MAVLink_message]]
) -> None:
    router, _ = logged
    vehicle.command_result = lambda _cmd: None
    with pytest.raises(LinkTimeoutError, match="vehicle 2: no COMMAND_ACK for MAV_CMD_COMPONENT_ARM_DISARM"):
        router.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), retries=1, timeout_s=0.1)
    assert sum(m.get_type() == "COMMAND_LONG" for m in vehicle.received) == 2


def test_a_started_command_is_polled_without_blocking_and_in_progress_waits_for_the_final_ack(
    vehicle: FakeVehicle, logged: tuple[Router, list[mavlink.MAVLink_message]]
) -> None:
    router, sink = logged
    answers = iter([mavlink.MAV_RESULT_IN_PROGRESS])
    vehicle.command_result = lambda _cmd: next(answers)
    pending = PendingCommand(router, *arm_command(), timeout_s=5.0)
    assert pending.poll() is None  # nothing has been read yet: no wait, no answer
    while not any(m.get_type() == "COMMAND_ACK" for m in sink):
        router.pump(1.0)
    assert pending.poll() is None  # IN_PROGRESS: still waiting, nothing resent
    vehicle.send(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0))
    while (result := pending.poll()) is None:
        router.pump(pending.remaining_s())
    assert result == mavlink.MAV_RESULT_ACCEPTED
    assert sum(m.get_type() == "COMMAND_LONG" for m in vehicle.received) == 1


def test_parameter_read(logged: tuple[Router, list[mavlink.MAVLink_message]]) -> None:
    router, _ = logged
    assert router.read_param(PARAM_MASS_KG) == pytest.approx(0.26)
    with pytest.raises(LinkTimeoutError, match="PARAM_VALUE NO_SUCH_PARAM"):
        router.read_param("NO_SUCH_PARAM", retries=0, timeout_s=0.1)


def test_message_interval_request(
    vehicle: FakeVehicle, logged: tuple[Router, list[mavlink.MAVLink_message]]
) -> None:
    router, _ = logged
    router.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50.0)
    request = next(m for m in vehicle.received if m.get_type() == "COMMAND_LONG")
    assert request.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    assert request.param1 == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert request.param2 == pytest.approx(20000.0)


def test_corrupt_frames_are_counted_and_skipped(
    vehicle: FakeVehicle, logged: tuple[Router, list[mavlink.MAVLink_message]]
) -> None:
    router, sink = logged
    frame = bytearray(
        mavlink.MAVLink_heartbeat_message(2, 3, 0, 1, 0, 3).pack(mavlink.MAVLink(None, srcSystem=2))
    )
    frame[-1] ^= 0xFF  # break the CRC
    vehicle.send_raw(bytes(frame))
    vehicle.heartbeat(custom_mode=CopterMode.LAND)
    router.wait_heartbeat(timeout_s=5.0)
    assert router.status.mode == CopterMode.LAND
    assert router.link.bad_frames >= 1
    assert len(sink) == 1


def test_link_loss_by_clock(vehicle: FakeVehicle) -> None:
    clock = FakeClock()
    link = VehicleLink(vehicle.connection, name="vehicle 2")
    try:
        router = Router(link, target_system=2, clock_s=clock, link_loss_timeout_s=1.0)
        vehicle.heartbeat()
        router.wait_heartbeat(timeout_s=5.0)
        clock.now_s = 0.9
        assert not router.link_lost()
        clock.now_s = 1.1
        assert router.link_lost()
    finally:
        link.close()


def test_peer_closing_tcp_raises(vehicle: FakeVehicle) -> None:
    link = VehicleLink(vehicle.connection, name="vehicle 2")
    try:
        vehicle.wait_connected()
        vehicle.disconnect()
        assert link.wait_readable(5.0)
        with pytest.raises(LinkClosedError, match="vehicle 2"):
            link.read()
    finally:
        link.close()


def test_nobody_listening_is_a_user_error() -> None:
    with socket.socket() as unused:  # bound but never listening: connections are refused
        unused.bind(("127.0.0.1", 0))
        port = unused.getsockname()[1]
    with pytest.raises(UserError, match=f"vehicle 9: cannot open MAVLink connection 'tcp:127.0.0.1:{port}'"):
        VehicleLink(f"tcp:127.0.0.1:{port}", name="vehicle 9")


def test_a_tcp_read_waits_for_telemetry_up_to_its_timeout(vehicle: FakeVehicle) -> None:
    """One recv with a kernel receive timeout: nothing within it reads as nothing, not as an error."""
    link = VehicleLink(vehicle.connection, name="vehicle 2")
    try:
        vehicle.wait_connected()
        assert link.read(timeout_s=0.05) == []
        vehicle.heartbeat(custom_mode=CopterMode.GUIDED)
        received: list = []
        for _ in range(100):  # the heartbeat may arrive in pieces; each read waits for more
            received += link.read(timeout_s=5.0)
            if received:
                break
        assert [m.get_type() for m in received] == ["HEARTBEAT"]
        assert link.read() == []  # without a timeout: nothing waiting, nothing read
    finally:
        link.close()
