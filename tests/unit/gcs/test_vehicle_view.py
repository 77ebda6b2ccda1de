"""One vehicle's state in the mission frame and on the swarm clock (gcs.vehicle.view)."""

from __future__ import annotations

import pytest

from gcs.vehicle.view import VehicleView
from protocols.frames import GeoPoint, geodetic_from_local_ned
from protocols.mavlink_dialect import mavlink

_ORIGIN = GeoPoint(-35.363261, 149.165230, 584.0)


class _Handlers:
    """The one thing the view asks of a router: a table of handlers by message type."""

    def __init__(self) -> None:
        self.table: dict[str, list] = {}

    def on(self, msg_type: str, handler) -> None:
        self.table.setdefault(msg_type, []).append(handler)

    def deliver(self, message: mavlink.MAVLink_message) -> None:
        for handler in self.table.get(message.get_type(), ()):
            handler(message)


def _view(clock_us=None) -> tuple[VehicleView, _Handlers]:
    handlers = _Handlers()
    return VehicleView(handlers, clock_us), handlers  # type: ignore[arg-type]


def _origin_message(point: GeoPoint) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_gps_global_origin_message(
        round(point.lat_deg * 1e7), round(point.lon_deg * 1e7), round(point.alt_m * 1e3), 0
    )


def _local(t_ms: int, north: float, east: float, down: float, *, ve: float = 0.0) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_local_position_ned_message(t_ms, north, east, down, 0.0, ve, 0.0)


def test_a_vehicle_whose_ekf_origin_is_3_m_east_is_placed_3_m_east() -> None:
    """Each autopilot's LOCAL_POSITION_NED is relative to its own EKF origin: the view anchors it."""
    view, handlers = _view()
    lat, lon, alt = geodetic_from_local_ned([0.0, 3.0, 0.0], _ORIGIN).tolist()
    handlers.deliver(_origin_message(GeoPoint(lat, lon, alt)))
    offset = view.anchor_on(_ORIGIN)
    assert offset == pytest.approx((3.0, 0.0, 0.0), abs=0.01)  # the origin's 1e-7 degree steps: ~1 cm
    handlers.deliver(_local(1000, 1.0, 0.0, -2.0))  # 1 m north of its origin, 2 m up
    assert view.pos_enu == pytest.approx((3.0, 1.0, 2.0), abs=0.01)


def test_without_an_origin_the_frame_cannot_be_anchored() -> None:
    view, _ = _view()
    with pytest.raises(ValueError, match="GPS_GLOBAL_ORIGIN"):
        view.anchor_on(_ORIGIN)


def test_shared_clock_stamps_are_swarm_time_and_nothing_is_extrapolated() -> None:
    view, handlers = _view(None)
    view.anchor((0.0, 0.0, 0.0))
    handlers.deliver(_local(48_220, 1.0, 2.0, -3.0))
    assert view.sample_t_us == 48_220_000
    assert view.position_at(48_220_000) == view.pos_enu == (2.0, 1.0, 3.0)


def test_own_clock_stamps_are_mapped_and_positions_extrapolated_to_the_step() -> None:
    now = {"us": 0}
    view, handlers = _view(lambda: now["us"])
    view.anchor((0.0, 0.0, 0.0))
    for k in range(10):  # the vehicle's clock runs 15 s behind the swarm's; 1 ms of latency
        now["us"] = 15_000_000 + 48_207_000 + k * 20_000 + 1000
        handlers.deliver(_local(48_207 + k * 20, 0.0, 0.0, 0.0, ve=2.0))  # 2 m/s east
    assert view.sample_t_us == 15_000_000 + 48_207_000 + 9 * 20_000 + 1000
    step_us = view.sample_t_us + 10_000
    assert view.position_at(step_us) == pytest.approx((0.02, 0.0, 0.0))
    # Never more than a quarter second ahead, however stale the sample.
    assert view.position_at(view.sample_t_us + 5_000_000) == pytest.approx((0.5, 0.0, 0.0))


def test_prearm_health_and_the_autopilots_words_are_kept() -> None:
    view, handlers = _view()
    prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    handlers.deliver(mavlink.MAVLink_sys_status_message(prearm, prearm, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert view.prearm_ok is False
    mark = view.text_mark()
    for text in (b"PreArm: Need 3D Fix", b"EKF3 IMU0 is using GPS", b"PreArm: Need 3D Fix"):
        handlers.deliver(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_CRITICAL, text))
    assert view.reasons("PreArm", since=mark) == ["PreArm: Need 3D Fix"]
    assert view.reasons(since=view.text_mark()) == []
    handlers.deliver(mavlink.MAVLink_sys_status_message(prearm, prearm, prearm, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert view.prearm_ok is True


def test_the_default_origin_puts_the_leader_exactly_on_its_start() -> None:
    from gcs.vehicle.view import mission_origin
    from protocols.codec import StandingPosition
    from protocols.frames import local_ned_from_geodetic
    from protocols.mission import load_mission
    from tests.scenarios.conftest import MISSIONS

    mission = load_mission(MISSIONS / "paper-s1-diamond.yaml")  # leader L starts at (0, 0, 0)
    leader = mission.vehicles[0].model_copy(update={"initial_position_m": (2.0, -3.0, 0.0)})
    moved = mission.model_copy(update={"vehicles": [leader, *mission.vehicles[1:]]})
    assert mission_origin(moved, None) is None  # not known before the leader says where it stands
    origin = mission_origin(moved, StandingPosition(1, _ORIGIN.lat_deg, _ORIGIN.lon_deg, _ORIGIN.alt_m))
    north, east, down = local_ned_from_geodetic([_ORIGIN.lat_deg, _ORIGIN.lon_deg, _ORIGIN.alt_m], origin)
    assert (east, north, -down) == pytest.approx(
        (2.0, -3.0, 0.0), abs=1e-5
    )  # the frames' closed-form round trip: micrometres
