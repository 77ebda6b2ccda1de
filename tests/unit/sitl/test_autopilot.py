"""The onboard autopilot through Fleet: arming, modes, takeoff, landing, RTL and the failsafe."""

from __future__ import annotations

import numpy as np
import pytest

from protocols.mavlink_profile import CopterMode
from sitl.core import EventKind, LandedState, MavResult, SimParams
from sitl.core import fleet as fleet_module
from tests.unit.sitl.conftest import CONTROL_PERIOD_US, fly, fly_until, hover_fraction, make_fleet, offboard


def _kinds(events: list) -> list[EventKind]:
    return [event.kind for event in events]


def test_takeoff_reaches_the_altitude_and_holds() -> None:
    fleet = make_fleet()
    assert fleet.set_mode(0, CopterMode.GUIDED).accepted
    assert fleet.arm(0).accepted
    assert fleet.takeoff(0, 5.0).accepted
    fleet.step(20_000)
    assert fleet.telemetry().landed_state[0] == LandedState.TAKEOFF
    events = fly_until(fleet, lambda f: f.telemetry().landed_state[0] != LandedState.TAKEOFF, 10.0)
    assert EventKind.TAKEOFF_DONE in _kinds(events)
    fly(fleet, 5.0)
    telemetry = fleet.telemetry()
    assert telemetry.pos_enu_m[0, 2] == pytest.approx(5.0, abs=0.05)
    np.testing.assert_allclose(telemetry.pos_enu_m[0, :2], [0.0, 0.0], atol=1e-6)
    assert np.abs(telemetry.vel_enu_mps[0]).max() < 0.02
    assert telemetry.landed_state[0] == LandedState.IN_AIR
    assert not telemetry.offboard_active[0]  # holding position, not following setpoints


def test_takeoff_is_refused_unless_guided_armed_and_on_the_ground() -> None:
    fleet = make_fleet()
    assert fleet.takeoff(0, 5.0).result is MavResult.DENIED  # LOITER
    fleet.set_mode(0, CopterMode.GUIDED)
    assert "armed" in fleet.takeoff(0, 5.0).reason
    fleet.arm(0)
    for bad in (float("nan"), -1.0, 0.0, 1e6):
        assert fleet.takeoff(0, bad).result is MavResult.DENIED
    assert fleet.takeoff(0, 3.0).accepted
    fly(fleet, 2.0)
    assert "flying" in fleet.takeoff(0, 3.0).reason


def test_land_descends_and_disarms_on_touchdown() -> None:
    fleet = make_fleet(positions=[(1.0, 2.0, 4.0)])
    fleet.set_mode(0, CopterMode.LOITER)
    fleet.arm(0)
    fly(fleet, 1.0)
    assert fleet.land(0).accepted
    fleet.step(20_000)
    assert fleet.telemetry().landed_state[0] == LandedState.LANDING
    events = fly_until(fleet, lambda f: not f.telemetry().armed[0], 15.0)
    assert _kinds(events) == [EventKind.LANDED, EventKind.DISARMED]
    telemetry = fleet.telemetry()
    assert telemetry.pos_enu_m[0, 2] == 0.0
    np.testing.assert_allclose(telemetry.pos_enu_m[0, :2], [1.0, 2.0], atol=0.05)
    assert telemetry.landed_state[0] == LandedState.ON_GROUND
    assert not telemetry.crashed[0]


def test_failsafe_holds_then_lands_when_setpoints_stop() -> None:
    params = SimParams(failsafe={"setpoint_timeout_s": 0.5, "land_after_s": 2.0})
    fleet = make_fleet(params=params, positions=[(0.0, 0.0, 6.0)])
    offboard(fleet)
    level = (np.zeros(3), hover_fraction(params))
    fly(fleet, 1.0, lambda f: level)
    assert fleet.telemetry().offboard_active[0]
    held_at = fleet.telemetry().pos_enu_m[0].copy()
    events = fly(fleet, 0.6)  # no setpoints any more
    assert [e.text for e in events if e.kind is EventKind.FAILSAFE] == ["Failsafe: setpoints lost, holding"]
    assert not fleet.telemetry().offboard_active[0]
    assert fleet.telemetry().mode[0] == CopterMode.GUIDED
    fly(fleet, 1.2)  # 1.8 s after the last setpoint: still holding
    np.testing.assert_allclose(fleet.telemetry().pos_enu_m[0], held_at, atol=0.05)
    assert fleet.telemetry().mode[0] == CopterMode.GUIDED
    events = fly(fleet, 0.8)  # 2.6 s: timeout 0.5 s + land_after 2 s have passed
    assert fleet.telemetry().mode[0] == CopterMode.LAND
    assert "Failsafe: no setpoints, landing" in [e.text for e in events]
    events = fly_until(fleet, lambda f: not f.telemetry().armed[0], 20.0)
    assert EventKind.LANDED in _kinds(events)
    assert not fleet.telemetry().crashed[0]


def test_a_new_setpoint_during_the_failsafe_hold_resumes_offboard_control() -> None:
    fleet = make_fleet(positions=[(0.0, 0.0, 6.0)])
    offboard(fleet)
    fly(fleet, 1.0)
    assert not fleet.telemetry().offboard_active[0]
    fleet.set_attitude_target(0, None, None)
    fleet.step(20_000)
    assert fleet.telemetry().offboard_active[0]


def test_guided_holds_position_until_the_first_setpoint_then_follows_it() -> None:
    fleet = make_fleet(positions=[(0.0, 0.0, 5.0)])
    fleet.set_mode(0, CopterMode.GUIDED)
    fleet.arm(0)
    fly(fleet, 2.0)
    telemetry = fleet.telemetry()
    assert not telemetry.offboard_active[0]
    assert telemetry.pos_enu_m[0, 2] == pytest.approx(5.0, abs=0.05)
    thrust = hover_fraction(fleet.params)
    fly(fleet, 1.0, lambda f: (np.array([0.0, 0.1, 0.0]), thrust))
    telemetry = fleet.telemetry()
    assert telemetry.offboard_active[0]
    assert telemetry.vel_enu_mps[0, 0] > 0.5  # a positive pitch flies east
    assert telemetry.euler_rad[0, 1] == pytest.approx(0.1, abs=0.005)


def test_setpoint_fields_left_out_keep_their_previous_values() -> None:
    fleet = make_fleet(positions=[(0.0, 0.0, 5.0)])
    offboard(fleet)
    fleet.set_attitude_target(0, np.array([0.0, 0.0, 0.3]), 0.5)
    fleet.set_attitude_target(0, None, 0.4)
    fleet.set_attitude_target(0, np.array([0.05, 0.0, 0.3]), None)
    fly(fleet, 1.0, lambda f: (None, None))
    telemetry = fleet.telemetry()
    assert telemetry.euler_rad[0, 0] == pytest.approx(0.05, abs=0.005)
    assert telemetry.thrust_n[0] == pytest.approx(0.4 * fleet.params.vehicle.max_thrust_n, rel=0.02)


@pytest.mark.parametrize(
    ("euler", "thrust"),
    [
        (np.array([np.nan, 0.0, 0.0]), 0.5),
        (np.array([0.0, np.inf, 0.0]), 0.5),
        (np.array([0.0, 2.0, 0.0]), 0.5),
        (np.array([4.0, 0.0, 0.0]), 0.5),
        (np.array([0.0, 0.0]), 0.5),
        (np.zeros((3, 1)), 0.5),
        (np.float64(0.1), 0.5),
        ([0.0, "up", 0.0], 0.5),
        ((0.0, 0.0, 0.0, 0.0), 0.5),
        (None, float("nan")),
        (None, 1.5),
        (None, -0.1),
    ],
)
def test_bad_setpoints_are_refused_and_never_reach_the_state(euler: np.ndarray | None, thrust: float) -> None:
    fleet = make_fleet(positions=[(0.0, 0.0, 5.0)])
    offboard(fleet)
    fly(fleet, 0.2, lambda f: (np.zeros(3), hover_fraction(f.params)))
    outcome = fleet.set_attitude_target(0, euler, thrust)
    assert outcome.result is MavResult.DENIED and outcome.reason
    fly(fleet, 0.2, lambda f: (None, None))
    state = fleet.true_state()
    assert np.all(np.isfinite(state))
    assert np.abs(state[[0, 2], 0]).max() < 1e-6  # still level


def test_arming_rules() -> None:
    fleet = make_fleet(count=2)
    assert fleet.set_mode(0, CopterMode.LAND).accepted
    assert "LAND" in fleet.arm(0).reason
    assert fleet.set_mode(0, CopterMode.RTL).accepted
    assert fleet.arm(0).result is MavResult.DENIED
    assert fleet.set_mode(0, 3).result is MavResult.UNSUPPORTED  # AUTO is not implemented
    assert fleet.set_mode(0, CopterMode.GUIDED).accepted
    assert fleet.arm(0).accepted
    assert fleet.arm(0).accepted  # arming twice is harmless
    assert fleet.arm(5).result is MavResult.DENIED  # no such vehicle
    assert fleet.telemetry().armed.tolist() == [True, False]


def test_disarm_is_refused_in_flight_unless_forced() -> None:
    fleet = make_fleet(positions=[(0.0, 0.0, 5.0)])
    fleet.arm(0)
    fly(fleet, 0.5)
    outcome = fleet.disarm(0)
    assert outcome.result is MavResult.DENIED and "flight" in outcome.reason
    assert fleet.telemetry().armed[0]
    assert fleet.disarm(0, force=True).accepted
    fly(fleet, 0.5)
    assert fleet.telemetry().vel_enu_mps[0, 2] < -3.0  # falls with the motors off


def test_disarm_on_the_ground_is_accepted() -> None:
    fleet = make_fleet()
    fleet.arm(0)
    fly(fleet, 0.2)
    telemetry = fleet.telemetry()
    assert telemetry.landed_state[0] == LandedState.ON_GROUND
    assert telemetry.rotor_speed_rad_s[0].min() > 0.0  # idling
    assert fleet.disarm(0).accepted
    fly(fleet, 0.1)
    assert fleet.telemetry().rotor_speed_rad_s[0].max() == 0.0


def test_rtl_returns_over_the_start_point_at_its_altitude_then_lands() -> None:
    fleet = make_fleet(positions=[(0.0, 0.0, 0.0)])
    fleet.set_mode(0, CopterMode.GUIDED)
    fleet.arm(0)
    fleet.takeoff(0, 4.0)
    fly_until(fleet, lambda f: f.telemetry().landed_state[0] == LandedState.IN_AIR, 10.0)
    fly(fleet, 2.0, lambda f: (np.array([0.0, 0.15, 0.0]), hover_fraction(f.params) / np.cos(0.15)))
    away = fleet.telemetry().pos_enu_m[0]
    assert away[0] > 2.0
    assert fleet.set_mode(0, CopterMode.RTL).accepted
    lowest_on_the_way = [float("inf")]

    def home_overhead(f):
        telemetry = f.telemetry()
        if abs(telemetry.pos_enu_m[0, 0]) > 0.5:
            lowest_on_the_way[0] = min(lowest_on_the_way[0], telemetry.pos_enu_m[0, 2])
        return not telemetry.armed[0]

    fly_until(fleet, home_overhead, 30.0)
    assert lowest_on_the_way[0] > away[2] - 0.5  # kept its altitude on the way back
    final = fleet.telemetry()
    np.testing.assert_allclose(final.pos_enu_m[0], [0.0, 0.0, 0.0], atol=0.6)
    assert not final.crashed[0]


def test_commands_act_at_the_next_physics_step_whatever_the_outer_loop_rate() -> None:
    fleet = make_fleet(params=SimParams(autopilot={"outer_rate_hz": 5.0}))
    fleet.set_mode(0, CopterMode.GUIDED)
    fleet.arm(0)
    fleet.step(2_000)
    weight = fleet.params.vehicle.mass_kg * fleet.params.vehicle.gravity_mps2
    assert fleet.telemetry().thrust_n[0] < 0.5 * weight  # idling on the ground
    fleet.takeoff(0, 3.0)
    fleet.step(2_000)
    assert fleet.telemetry().thrust_n[0] > weight  # climbing at once, not at the next 200 ms tick
    fleet.set_attitude_target(0, np.array([0.0, 0.0, 0.0]), 0.0)
    fleet.step(2_000)
    assert fleet.telemetry().offboard_active[0]
    assert fleet.telemetry().thrust_n[0] == 0.0


def test_the_offboard_flight_shortcut_changes_nothing() -> None:
    """A tick skipped because every vehicle follows fresh setpoints gives what the state machine gives.

    Three vehicles fly offboard (the shortcut taken), then one stops answering (failsafe hold and
    LAND: the state machine runs), then answers again; the fleet without the shortcut must match
    it bit for bit, events included.
    """
    params = SimParams(failsafe={"setpoint_timeout_s": 0.2, "land_after_s": 0.4})
    positions = [(0.0, 0.0, 5.0), (3.0, 0.0, 5.0), (0.0, 3.0, 5.0)]
    fast, reference = (make_fleet(3, params=params, positions=positions) for _ in range(2))
    taken = []
    shortcut = fast._autopilot._all_following
    fast._autopilot._all_following = lambda t_us: taken.append(shortcut(t_us)) or taken[-1]
    reference._autopilot._all_following = lambda t_us: False
    tilt = (np.array([0.05, -0.03, 0.2]), hover_fraction(params) * 1.02)
    logs: list[list[str]] = [[], []]
    for log, fleet in zip(logs, (fast, reference), strict=True):
        offboard(fleet)
        for seconds, indices in ((1.0, [0, 1, 2]), (0.8, [0, 2]), (0.5, [0, 1, 2])):
            events = fly(fleet, seconds, lambda f: tilt, indices)
            log.extend(f"{e.t_us} {e.index} {e.text}" for e in events)
    assert any(taken) and not all(taken)
    assert "Failsafe: no setpoints, landing" in " ".join(logs[0])
    assert logs[0] == logs[1]
    np.testing.assert_array_equal(fast.true_state(), reference.true_state())
    assert fast.telemetry().mode.tolist() == reference.telemetry().mode.tolist()


def test_offboard_flight_runs_a_control_period_per_kernel_call(monkeypatch: pytest.MonkeyPatch) -> None:
    """The ticks skipped in offboard flight let the kernel integrate the whole period at once."""
    fleet = make_fleet(2, positions=[(0.0, 0.0, 5.0), (3.0, 0.0, 5.0)])
    offboard(fleet)
    level = (np.zeros(3), hover_fraction(fleet.params))
    fly(fleet, 0.2, lambda f: level)  # following from here on
    calls = []
    advance = fleet_module.advance
    monkeypatch.setattr(fleet_module, "advance", lambda **kw: calls.append(kw["steps"]) or advance(**kw))
    fly(fleet, 0.2, lambda f: level)
    steps_per_period = CONTROL_PERIOD_US // fleet.params.physics_step_us
    assert calls == [steps_per_period] * 10
    assert fleet.telemetry().offboard_active.all()
