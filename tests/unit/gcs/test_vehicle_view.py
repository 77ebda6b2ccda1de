"""One vehicle's state in the mission frame and on the swarm clock, and the telemetry it refuses to
believe (gcs.vehicle.view, gcs.core.plausibility)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.plausibility import (
    JUMP_SLACK_M,
    MAX_SPEED_MPS,
    PLAUSIBLE_MARGIN_M,
    REBOOT_SAMPLES,
    WORLD_BOUNDS,
    Bounds,
)
from gcs.vehicle.router import VehicleStatus
from gcs.vehicle.view import VehicleView, plausible_bounds
from protocols.frames import GeoPoint, geodetic_from_local_ned
from protocols.mavlink_dialect import mavlink

_ORIGIN = GeoPoint(-35.363261, 149.165230, 584.0)


class _Handlers:
    """What the view asks of a router: a table of handlers by message type, the autopilot's
    component id and the status (whose count of foreign messages the view reports)."""

    target_component = 1

    def __init__(self) -> None:
        self.table: dict[str, list] = {}
        self.status = VehicleStatus()
        self._mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def on(self, msg_type: str, handler) -> None:
        self.table.setdefault(msg_type, []).append(handler)

    def deliver(self, message: mavlink.MAVLink_message, component: int = 1) -> None:
        """Hand a message over as the vehicle (system 1) sent it from ``component``."""
        self._mav.srcComponent = component
        message.pack(self._mav)  # stamps the header with the sender's ids, as a received frame has
        for handler in self.table.get(message.get_type(), ()):
            handler(message)


def _view(clock_us=None, bounds: Bounds = WORLD_BOUNDS) -> tuple[VehicleView, _Handlers]:
    handlers = _Handlers()
    return VehicleView(handlers, clock_us, bounds=bounds), handlers  # type: ignore[arg-type]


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


def test_anchoring_places_the_newest_sample_before_the_next_one_arrives() -> None:
    """The start check reads the position right after anchoring; on a loaded host the next sample
    may be late, and the vehicle then read as standing at its own EKF origin (a CI failure)."""
    view, handlers = _view()
    handlers.deliver(_local(1000, 0.0, 0.0, 0.0))
    view.anchor((-3.0, 0.0, 0.0))
    assert view.pos_enu == (-3.0, 0.0, 0.0)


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


# --- plausibility -------------------------------------------------------------------------------


def _attitude(t_ms: int, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_attitude_message(t_ms, roll, pitch, yaw, 0.0, 0.0, 0.0)


def _flying(bounds: Bounds = WORLD_BOUNDS) -> tuple[VehicleView, _Handlers]:
    """A view anchored on the mission frame with one good sample at 10 s, 2 m up."""
    view, handlers = _view(bounds=bounds)
    view.anchor((0.0, 0.0, 0.0))
    handlers.deliver(_local(10_000, 1.0, 2.0, -2.0))
    handlers.deliver(_attitude(10_000, 0.1, 0.0, 0.0))
    return view, handlers


@pytest.mark.parametrize("field", ["x", "y", "z", "vx", "vy", "vz"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_non_finite_position_is_dropped_counted_and_the_last_good_sample_kept(
    field: str, value: float
) -> None:
    view, handlers = _flying()
    message = _local(10_020, 1.0, 2.0, -2.0)
    setattr(message, field, value)
    handlers.deliver(message)
    assert view.pos_enu == (2.0, 1.0, 2.0) and view.vel_enu == (0.0, 0.0, 0.0)
    assert view.stamp_ms == 10_000 and view.samples == 1
    assert view.drops == {"non-finite": 1}
    assert view.implausible is not None and view.implausible.startswith("LOCAL_POSITION_NED at 10020 ms: ")
    assert ("nan" if math.isnan(value) else "inf") in view.implausible
    handlers.deliver(_local(10_040, 1.0, 2.0, -2.0))  # the next good sample is taken again
    assert view.implausible is None and view.stamp_ms == 10_040
    assert view.last_drop is not None and view.last_drop.problem.kind == "non-finite"


def test_a_position_of_1e30_m_is_dropped_as_out_of_bounds() -> None:
    view, handlers = _flying()
    handlers.deliver(_local(10_020, 1e30, 0.0, -2.0))
    assert view.drops == {"out of bounds": 1}
    assert view.pos_enu == (2.0, 1.0, 2.0)


def test_the_mission_bounds_believe_a_vehicle_past_its_fence_but_not_far_beyond_it() -> None:
    from protocols.mission import load_mission
    from tests.scenarios.conftest import MISSIONS

    bounds = plausible_bounds(load_mission(MISSIONS / "paper-s1-diamond.yaml"))  # fence x in -20..20
    assert bounds.min_m[0] == -20.0 - PLAUSIBLE_MARGIN_M and bounds.max_m[0] == 20.0 + PLAUSIBLE_MARGIN_M
    view, handlers = _flying(bounds)
    handlers.deliver(_local(11_000, 0.0, 50.0, -2.0))  # 30 m east of the fence: seen, for the geofence
    assert view.pos_enu == (50.0, 0.0, 2.0) and not view.drops
    handlers.deliver(_local(11_500, 0.0, 115.0, -2.0))  # 65 m in half a second: a jump
    handlers.deliver(_local(20_000, 0.0, 200.0, -2.0))
    assert view.drops == {"jump": 1, "out of bounds": 1} and view.pos_enu == (50.0, 0.0, 2.0)


def test_before_the_frame_is_anchored_only_the_world_extent_bounds_positions() -> None:
    view, handlers = _view(bounds=Bounds((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)))
    handlers.deliver(_local(1000, 300.0, 0.0, 0.0))  # its own EKF frame: nothing to judge it by yet
    assert view.pos_enu == (0.0, 300.0, 0.0) and not view.drops


def test_anchoring_the_frame_is_not_a_jump() -> None:
    view, handlers = _view()
    handlers.deliver(_local(1000, 0.0, 0.0, 0.0))
    view.anchor((400.0, -250.0, 0.0))
    handlers.deliver(_local(1020, 0.0, 0.0, 0.0))
    assert view.pos_enu == (400.0, -250.0, 0.0) and not view.drops


def test_speeds_beyond_a_multirotor_s_and_jumps_beyond_them_are_dropped() -> None:
    view, handlers = _flying()
    handlers.deliver(_local(10_020, 1.0, 2.0, -2.0, ve=MAX_SPEED_MPS + 1.0))
    assert view.drops == {"too fast": 1}
    step_m = MAX_SPEED_MPS * 0.02 + JUMP_SLACK_M
    handlers.deliver(_local(10_020, 1.0, 2.0 + step_m + 0.1, -2.0))  # farther than 20 ms allow
    assert view.drops == {"too fast": 1, "jump": 1}
    handlers.deliver(_local(10_020, 1.0, 2.0 + step_m - 0.1, -2.0))  # as far as they do
    assert view.pos_enu == pytest.approx((2.0 + step_m - 0.1, 1.0, 2.0))


@pytest.mark.parametrize(
    ("roll", "pitch", "yaw", "kind"),
    [
        (math.nan, 0.0, 0.0, "non-finite"),
        (0.0, math.inf, 0.0, "non-finite"),
        (0.0, 0.0, -math.nan, "non-finite"),
        (0.0, 2.0, 0.0, "attitude"),
        (7.0, 0.0, 0.0, "attitude"),
        (0.0, 0.0, 1e9, "attitude"),
    ],
)
def test_an_impossible_attitude_is_dropped_and_the_last_one_kept(
    roll: float, pitch: float, yaw: float, kind: str
) -> None:
    view, handlers = _flying()
    before = view.euler
    handlers.deliver(_attitude(10_020, roll, pitch, yaw))
    assert view.euler == before and view.drops == {kind: 1}
    handlers.deliver(_attitude(10_040, 0.0, 0.0, 6.0))  # a 0..2π yaw convention is believed
    assert view.euler != before and view.drops == {kind: 1}


def test_time_running_backwards_is_dropped_while_the_genuine_stream_flies_on() -> None:
    view, handlers = _flying()
    for k in range(1, 30):  # a forger replaying old samples between the vehicle's own
        handlers.deliver(_local(10_000 + 20 * k, 1.0, 2.0 + 0.01 * k, -2.0))
        handlers.deliver(_local(5_000 + 20 * k, 1.0, 9.0, -2.0))
    assert view.drops == {"backwards": 29}
    assert view.stamp_ms == 10_000 + 20 * 29 and view.pos_enu[0] == pytest.approx(2.29)
    assert view.reboots == 0
    assert view.last_drop is not None and "a reboot or a forgery" in view.last_drop.reason


def test_a_reboot_is_accepted_once_enough_samples_agree_on_the_new_clock() -> None:
    now = {"us": 50_000_000}
    view, handlers = _view(lambda: now["us"])
    view.anchor((0.0, 0.0, 0.0))
    handlers.deliver(_local(40_000, 0.0, 0.0, 0.0))
    for k in range(REBOOT_SAMPLES):  # booted again: its clock restarts near zero
        now["us"] += 20_000
        handlers.deliver(_local(300 + 20 * k, 0.0, 0.0, 0.0))
    assert view.drops == {"backwards": REBOOT_SAMPLES - 1}
    assert view.reboots == 1 and view.stamp_ms == 300 + 20 * (REBOOT_SAMPLES - 1)
    assert view.sample_t_us == now["us"]  # the clock mapping started again from the new boot


def test_a_forged_stamp_from_the_future_is_undone_by_the_genuine_stream() -> None:
    view, handlers = _flying()
    handlers.deliver(_local(4_000_000, 1.0, 2.0, -2.0))  # plausible, far ahead: taken
    assert view.stamp_ms == 4_000_000
    for k in range(1, REBOOT_SAMPLES + 1):
        handlers.deliver(_local(10_000 + 20 * k, 1.0, 2.0, -2.0))
    assert view.stamp_ms == 10_000 + 20 * REBOOT_SAMPLES and view.implausible is None


def test_in_real_time_a_stamp_running_ahead_of_its_arrival_is_refused_at_once() -> None:
    now = {"us": 90_000_000}
    view, handlers = _view(lambda: now["us"])
    view.anchor((0.0, 0.0, 0.0))
    handlers.deliver(_local(10_000, 0.0, 0.0, 0.0))
    now["us"] += 20_000
    handlers.deliver(_local(10_000 + 20 + 1_500, 0.0, 0.0, 0.0))  # 1.5 s of stamps in 20 ms
    assert view.drops == {"ahead": 1} and view.stamp_ms == 10_000
    assert view.last_drop is not None and "runs ahead of its arrival" in view.last_drop.reason
    handlers.deliver(_local(10_020, 0.0, 0.0, 0.0))  # the genuine stream goes on at once
    now["us"] += 3_000_000  # a link silent for 3 s, then the stamps 3 s on: no forgery
    handlers.deliver(_local(13_040, 0.0, 0.0, 0.0))
    assert view.stamp_ms == 13_040 and view.drops == {"ahead": 1}


def test_positions_from_another_component_of_the_vehicle_are_not_the_autopilot_s() -> None:
    view, handlers = _flying()
    handlers.deliver(_local(10_020, 5.0, 5.0, -5.0), component=191)  # a companion computer
    handlers.deliver(_attitude(10_020, 0.5, 0.5, 0.5), component=191)
    assert view.drops == {"foreign component": 2} and view.pos_enu == (2.0, 1.0, 2.0)


def test_messages_from_other_systems_counted_by_the_router_are_reported_with_the_drops() -> None:
    view, handlers = _flying()
    handlers.status.foreign_messages = 7
    assert view.drops == {"foreign system": 7}


def test_coordinates_that_are_no_place_on_earth_are_dropped() -> None:
    view, handlers = _view()
    handlers.deliver(mavlink.MAVLink_global_position_int_message(0, 95 * 10**7, 0, 0, 0, 0, 0, 0, 0))
    handlers.deliver(_origin_message(GeoPoint(0.0, 0.0, 60_000.0)))
    assert view.global_position is None and view.ekf_origin is None
    assert view.drops == {"bad coordinates": 2}


_HOSTILE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from([math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e30, 0.0]),
)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(
    st.lists(
        st.tuples(st.integers(0, 2**32 - 1), st.tuples(*[_HOSTILE] * 6), st.tuples(*[_HOSTILE] * 3)),
        min_size=1,
        max_size=20,
    )
)
def test_no_hostile_telemetry_raises_or_reaches_the_state(samples) -> None:
    view, handlers = _flying(Bounds((-50.0, -50.0, -1.0), (50.0, 50.0, 50.0)))
    for t_ms, (n, e, d, vn, ve, vd), (roll, pitch, yaw) in samples:
        handlers.deliver(mavlink.MAVLink_local_position_ned_message(t_ms, n, e, d, vn, ve, vd))
        handlers.deliver(_attitude(t_ms, roll, pitch, yaw))
        assert all(math.isfinite(c) for c in view.pos_enu + view.vel_enu + view.euler)
        assert view.bounds.contains(view.pos_enu) and math.hypot(*view.vel_enu) <= MAX_SPEED_MPS
    assert view.samples + sum(view.drops.values()) >= len(samples)
