"""The geofence in flight: outside now, a breach ahead within the braking distance, setpoints clamped
(gcs.core.geofence)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core.braking import BrakingReference
from gcs.core.geofence import check_geofence, clamp_to_fence
from gcs.core.plausibility import Bounds
from gcs.core.reference import ReferenceSample
from protocols.mission_models import Geofence

FENCE = Geofence(min_m=(-20.0, -20.0, 0.0), max_m=(20.0, 30.0, 25.0))  # the paper's S1
DECEL = 1.0  # the hold's braking (reference max_acc_mps2)


def test_a_vehicle_at_rest_inside_is_well_and_its_margin_is_to_the_nearest_face() -> None:
    status = check_geofence(FENCE, (5.0, 0.0, 10.0), (0.0, 0.0, 0.0), max_decel_mps2=DECEL)
    assert not status.outside and not status.breach_ahead
    assert status.margin_m == 10.0 and status.face == "z min" and status.face_m == 0.0
    assert status.reason("vehicle 2 (F1)") is None


def test_a_vehicle_outside_is_named_with_how_far_and_which_face() -> None:
    status = check_geofence(FENCE, (284.0, 3.0, 10.0), (1.0, 0.0, 0.0), max_decel_mps2=DECEL)
    assert status.outside and not status.breach_ahead
    assert status.margin_m == pytest.approx(-264.0)
    assert status.reason("vehicle 2 (F1)") == "vehicle 2 (F1) is 264.00 m outside the geofence (x max 20 m)"


@pytest.mark.parametrize(("speed_mps", "ahead"), [(4.0, False), (5.0, True)])
def test_a_breach_ahead_is_a_stop_beyond_the_fence_at_the_braking_deceleration(
    speed_mps: float, ahead: bool
) -> None:
    # 15 m from the x max face; the smoothstep brake stops 0.75 v^2 / a on: 12 m at 4 m/s, 18.75 m at 5.
    status = check_geofence(FENCE, (5.0, 0.0, 10.0), (speed_mps, 0.0, 0.0), max_decel_mps2=DECEL)
    assert not status.outside and status.breach_ahead is ahead
    assert status.stop_enu_m[0] == pytest.approx(5.0 + 0.75 * speed_mps**2 / DECEL)
    if ahead:
        assert status.reason("vehicle 1 (L)") == (
            "vehicle 1 (L) would stop 3.75 m past the geofence's x max if it braked now"
        )


def test_the_reaction_time_flies_on_before_braking() -> None:
    # 12 m of braking at 4 m/s leaves 3 m: a second of reaction (4 m) is a breach, 0.02 s is not.
    assert not check_geofence(
        FENCE, (5.0, 0, 10), (4.0, 0, 0), max_decel_mps2=DECEL, reaction_s=0.02
    ).breach_ahead
    assert check_geofence(FENCE, (5.0, 0, 10), (4.0, 0, 0), max_decel_mps2=DECEL, reaction_s=1.0).breach_ahead


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    pos=st.tuples(*[st.floats(-100.0, 100.0)] * 3),
    vel=st.tuples(*[st.floats(-30.0, 30.0)] * 3),
    decel=st.floats(0.05, 20.0),
    reaction_s=st.floats(0.0, 1.0),
)
def test_the_predicted_stop_is_where_the_hold_s_brake_comes_to_rest(*, pos, vel, decel, reaction_s) -> None:
    # The float fast path against the brake it predicts, started after the reaction time.
    status = check_geofence(FENCE, pos, vel, max_decel_mps2=decel, reaction_s=reaction_s)
    start = np.asarray(pos) + np.asarray(vel) * reaction_s
    braking = BrakingReference.from_sample(ReferenceSample(start, np.asarray(vel), np.zeros(3)), 0.0, decel)
    np.testing.assert_allclose(
        status.stop_enu_m, braking.sample(braking.duration_s + 1.0).pos_enu_m, atol=1e-9
    )


def test_without_the_floor_landing_and_standing_on_the_ground_are_no_breach() -> None:
    on_ground = check_geofence(FENCE, (0.0, 0.0, -0.01), (0.0, 0.0, 0.0), max_decel_mps2=DECEL, floor=False)
    assert not on_ground.outside and on_ground.face != "z min"
    landing = check_geofence(FENCE, (0.0, 0.0, 0.3), (0.0, 0.0, -1.0), max_decel_mps2=DECEL, floor=False)
    assert not landing.breach_ahead
    assert check_geofence(FENCE, (0.0, 0.0, 0.3), (0.0, 0.0, -1.0), max_decel_mps2=DECEL).breach_ahead


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_position_that_is_not_a_number_is_held_to_be_outside(bad: float) -> None:
    status = check_geofence(FENCE, (bad, 0.0, 5.0), (0.0, 0.0, 0.0), max_decel_mps2=DECEL)
    assert status.outside
    assert status.reason("vehicle 3 (F2)") == (
        "vehicle 3 (F2) has no finite position or velocity: it cannot be kept in the geofence"
    )
    assert check_geofence(FENCE, (0.0, 0.0, 5.0), (0.0, bad, 0.0), max_decel_mps2=DECEL).outside


def test_the_braking_deceleration_must_be_positive() -> None:
    with pytest.raises(ValueError, match="max_decel_mps2"):
        check_geofence(FENCE, (0.0, 0.0, 5.0), (1.0, 0.0, 0.0), max_decel_mps2=0.0)


def test_a_setpoint_is_clamped_into_the_inset_fence_and_a_narrow_axis_to_its_middle() -> None:
    assert clamp_to_fence(FENCE, (50.0, -30.0, 12.0), inset_m=1.0) == (19.0, -19.0, 12.0)
    assert clamp_to_fence(FENCE, (0.0, 0.0, 30.0), inset_m=13.0) == (0.0, 0.0, 12.5)  # z: 0..25
    assert clamp_to_fence(FENCE, (0.0, 0.0, -2.0), inset_m=1.0, floor=False) == (0.0, 0.0, -2.0)


_COORD = st.floats(-1e4, 1e4)
_VEC = st.tuples(_COORD, _COORD, _COORD)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    corner=_VEC,
    size=st.tuples(*[st.floats(0.5, 500.0)] * 3),
    point=_VEC,
    vel=st.tuples(*[st.floats(-50.0, 50.0)] * 3),
    decel=st.floats(0.1, 20.0),
    inset=st.floats(0.0, 50.0),
)
def test_the_check_agrees_with_the_box_and_clamped_setpoints_are_inside(
    *, corner, size, point, vel, decel, inset
) -> None:
    fence = Bounds(corner, tuple(c + s for c, s in zip(corner, size, strict=True)))
    status = check_geofence(fence, point, vel, max_decel_mps2=decel)
    assert status.outside is not fence.contains(point)
    assert not (status.outside and status.breach_ahead)
    if not status.outside and not status.breach_ahead:
        assert fence.contains(status.stop_enu_m)
    clamped = clamp_to_fence(fence, point, inset_m=inset)
    assert fence.contains(clamped)
    assert clamp_to_fence(fence, clamped, inset_m=inset) == clamped
