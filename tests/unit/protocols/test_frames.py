"""Property tests of protocols/frames.py: ENU/NED, Euler/quaternion, WGS84, thrust scaling.

The attitude tests check the exact relation the module claims, ``R_ned_frd = T · R_enu_flu · B``,
with rotation matrices built independently here, and the sign that matters most in flight: a
pitch of −5° at yaw 0 on the wire accelerates the vehicle north.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from protocols import frames
from protocols.thrust_vector import ThrustLimits, acceleration_from_attitude, attitude_from_acceleration

COORD = st.floats(-1e6, 1e6, allow_nan=False)
VECTORS = st.tuples(COORD, COORD, COORD).map(np.array)
ANGLE = st.floats(-math.pi, math.pi, allow_nan=False, exclude_max=True)
# Away from gimbal lock (|pitch| = 90°), where roll and yaw are not separable.
PITCH = st.floats(-math.pi / 2 + 0.05, math.pi / 2 - 0.05)
EULER = st.tuples(ANGLE, PITCH, ANGLE).map(np.array)
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])
MASS_KG = 0.26
G = 9.81


def angle_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(frames.wrap_angle(np.asarray(a) - np.asarray(b)))))


def zyx_matrix(euler_rad: np.ndarray) -> np.ndarray:
    """Rotation matrix of Z-Y-X Euler angles ``[roll, pitch, yaw]``, written out by hand."""
    roll, pitch, yaw = euler_rad
    rx = np.array([[1, 0, 0], [0, math.cos(roll), -math.sin(roll)], [0, math.sin(roll), math.cos(roll)]])
    ry = np.array([[math.cos(pitch), 0, math.sin(pitch)], [0, 1, 0], [-math.sin(pitch), 0, math.cos(pitch)]])
    rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    return rz @ ry @ rx


def test_enu_to_ned_swaps_east_north_and_flips_up() -> None:
    np.testing.assert_array_equal(frames.enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(VECTORS)
def test_enu_ned_enu_round_trip(vec: np.ndarray) -> None:
    np.testing.assert_array_equal(frames.ned_to_enu(frames.enu_to_ned(vec)), vec)


def test_conversions_work_on_a_whole_swarm_at_once() -> None:
    swarm = np.arange(12.0).reshape(4, 3)
    np.testing.assert_array_equal(frames.enu_to_ned(swarm)[2], frames.enu_to_ned(swarm[2]))
    assert frames.quaternion_from_euler(np.zeros((5, 3))).shape == (5, 4)


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(EULER)
def test_euler_quaternion_euler_round_trip(euler: np.ndarray) -> None:
    q = frames.quaternion_from_euler(euler)
    assert frames.is_unit_quaternion(q, tolerance=1e-9)
    assert q[0] >= 0.0  # canonical: w first and non-negative
    assert angle_error(frames.euler_from_quaternion(q), euler) < 1e-9


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(EULER)
def test_quaternion_is_w_first_and_matches_the_zyx_matrix(euler: np.ndarray) -> None:
    w, x, y, z = frames.quaternion_from_euler(euler)
    matrix = Rotation.from_quat([x, y, z, w]).as_matrix()  # scipy's own order is [x, y, z, w]
    np.testing.assert_allclose(matrix, zyx_matrix(euler), atol=1e-9)


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(EULER)
def test_paper_ned_euler_round_trip(euler: np.ndarray) -> None:
    assert angle_error(frames.euler_paper_from_ned(frames.euler_ned_from_paper(euler)), euler) < 1e-12


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(EULER)
def test_paper_attitude_maps_exactly_to_the_ned_frd_rotation(euler_paper: np.ndarray) -> None:
    expected = ENU_TO_NED @ zyx_matrix(euler_paper) @ FLU_TO_FRD
    q = frames.quaternion_ned_from_paper(euler_paper)
    matrix = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(matrix, expected, atol=1e-9)
    assert angle_error(frames.euler_paper_from_quaternion_ned(q), euler_paper) < 1e-9
    assert frames.quaternion_ned_from_paper_floats(*euler_paper.tolist()) == tuple(q.tolist())


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(EULER, st.tuples(*[st.floats(-5.0, 5.0)] * 3).map(np.array))
def test_body_rates_match_the_numerical_derivative_of_the_attitude(
    euler: np.ndarray, rates: np.ndarray
) -> None:
    h = 1e-6
    derivative = (zyx_matrix(euler + h * rates) - zyx_matrix(euler - h * rates)) / (2 * h)
    omega = zyx_matrix(euler).T @ derivative  # skew-symmetric [ω]× in the body frame
    expected = np.array([omega[2, 1], omega[0, 2], omega[1, 0]])
    np.testing.assert_allclose(frames.body_rates_from_euler_rates(euler, rates), expected, atol=1e-5)


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(st.tuples(*[st.floats(-5.0, 5.0)] * 3).map(np.array))
def test_euler_rate_flip_round_trips(rates: np.ndarray) -> None:
    np.testing.assert_array_equal(
        frames.euler_rates_paper_from_ned(frames.euler_rates_ned_from_paper(rates)), rates
    )


def test_yaw_zero_on_the_wire_faces_north_which_is_paper_yaw_pi_over_two() -> None:
    paper = frames.euler_paper_from_ned([0.0, 0.0, 0.0])
    assert paper[2] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(
        frames.euler_ned_from_paper([0.0, 0.0, math.pi / 2]), [0.0, 0.0, 0.0], atol=1e-15
    )


@pytest.mark.parametrize("wire_yaw_deg", [0.0, 90.0, -135.0])
def test_pitch_minus_five_degrees_on_the_wire_accelerates_along_the_nose(wire_yaw_deg: float) -> None:
    """Nose down 5° (NED pitch −5°) at wire yaw 0 is paper θ = +5° at ψ = 90°: it accelerates north."""
    wire = np.deg2rad([0.0, -5.0, wire_yaw_deg])
    paper = frames.euler_paper_from_ned(wire)
    assert paper[1] == pytest.approx(math.radians(5.0))
    hover_thrust_n = MASS_KG * G / math.cos(math.radians(5.0))
    acc_enu = acceleration_from_attitude(paper, hover_thrust_n, MASS_KG, G)
    nose_ned = np.array([math.cos(wire[2]), math.sin(wire[2]), 0.0])
    expected_ned = G * math.tan(math.radians(5.0)) * nose_ned
    np.testing.assert_allclose(frames.enu_to_ned(acc_enu), expected_ned, atol=1e-12)
    if wire_yaw_deg == 0.0:
        assert acc_enu[1] > 0.8 and abs(acc_enu[0]) < 1e-12  # north, not east


def test_a_northward_demand_gives_a_nose_down_pitch_on_the_wire() -> None:
    limits = ThrustLimits(mass_kg=MASS_KG, max_thrust_n=2 * MASS_KG * G, max_tilt_rad=math.radians(30))
    euler_paper, _thrust = attitude_from_acceleration([0.0, 1.0, 0.0], math.pi / 2, limits)
    wire = frames.euler_ned_from_paper(euler_paper)
    assert wire[1] < 0.0  # nose down
    assert wire[2] == pytest.approx(0.0, abs=1e-12)  # facing north


HOME = st.builds(
    frames.GeoPoint,
    lat_deg=st.floats(-80.0, 80.0),
    lon_deg=st.floats(-180.0, 180.0),
    alt_m=st.floats(-100.0, 3000.0),
)
LOCAL = st.tuples(
    st.floats(-10_000.0, 10_000.0), st.floats(-10_000.0, 10_000.0), st.floats(-1000.0, 1000.0)
).map(np.array)


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(LOCAL, HOME)
def test_local_wgs84_local_round_trip_within_a_millimetre_over_ten_km(pos_ned: np.ndarray, home) -> None:
    geodetic = frames.geodetic_from_local_ned(pos_ned, home)
    back = frames.local_ned_from_geodetic(geodetic, home)
    assert float(np.max(np.abs(back - pos_ned))) < 1e-3


def test_wgs84_north_is_north() -> None:
    home = frames.GeoPoint(47.0, 8.0, 400.0)
    lat, lon, alt = frames.geodetic_from_local_ned([1000.0, 0.0, -10.0], home)
    assert lat > home.lat_deg and lon == pytest.approx(home.lon_deg, abs=1e-9)
    assert (lat - home.lat_deg) * 111_200 == pytest.approx(1000.0, rel=0.01)
    assert alt == pytest.approx(410.0, abs=0.1)


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(st.floats(0.1, 100.0), st.floats(0.0, 1.0))
def test_thrust_scaling_round_trips_inside_the_range(max_thrust_n: float, fraction: float) -> None:
    thrust_n = fraction * max_thrust_n
    assert frames.normalised_thrust(thrust_n, max_thrust_n) == pytest.approx(fraction, abs=1e-12)
    assert frames.thrust_newtons(
        frames.normalised_thrust(thrust_n, max_thrust_n), max_thrust_n
    ) == pytest.approx(thrust_n, rel=1e-12, abs=1e-12)


def test_thrust_scaling_clips_and_rejects_a_non_positive_maximum() -> None:
    np.testing.assert_array_equal(frames.normalised_thrust([-1.0, 5.0, 20.0], 10.0), [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(frames.thrust_newtons([-0.5, 1.5], 10.0), [0.0, 10.0])
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="maximum thrust must be positive"):
            frames.normalised_thrust(1.0, bad)
        with pytest.raises(ValueError, match="maximum thrust must be positive"):
            frames.thrust_newtons(0.5, bad)


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(st.floats(-1e4, 1e4))
def test_wrap_angle_lands_in_half_open_range_and_keeps_the_direction(angle: float) -> None:
    wrapped = float(frames.wrap_angle(angle))
    assert -math.pi <= wrapped < math.pi
    assert math.cos(wrapped) == pytest.approx(math.cos(angle), abs=1e-9)
    assert math.sin(wrapped) == pytest.approx(math.sin(angle), abs=1e-9)


def test_wrap_angle_just_below_minus_pi_stays_in_the_half_open_range() -> None:
    assert float(frames.wrap_angle(np.nextafter(-math.pi, -4.0))) < math.pi


def test_euler_from_quaternion_at_gimbal_lock_does_not_warn_and_keeps_the_rotation() -> None:
    q = frames.quaternion_from_euler([0.1, math.pi / 2, 0.3])
    euler = frames.euler_from_quaternion(q)  # a warning would be an error here (pyproject)
    assert euler[1] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(zyx_matrix(euler), zyx_matrix(np.array([0.1, math.pi / 2, 0.3])), atol=1e-7)


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(EULER)
def test_one_attitude_with_floats_maps_like_a_swarm_with_numpy(euler: np.ndarray) -> None:
    """A message or setpoint takes the float path, a swarm's arrays the numpy one: the same map."""
    many = np.stack([euler, euler])
    np.testing.assert_array_equal(frames.euler_ned_from_paper(euler), frames.euler_ned_from_paper(many)[0])
    np.testing.assert_array_equal(frames.euler_paper_from_ned(euler), frames.euler_paper_from_ned(many)[0])


@pytest.mark.parametrize("yaw", [-math.pi, -math.pi + 1e-17, math.pi, 3 * math.pi / 2, -7.0, 0.0, 1e-300])
def test_one_yaw_wraps_like_the_array_form(yaw: float) -> None:
    one = frames.euler_paper_from_ned([0.0, 0.0, yaw])[2]
    assert one == frames.wrap_angle(np.array([np.pi / 2.0 - yaw]))[0]
    assert -math.pi <= one < math.pi


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(VECTORS, EULER)
def test_float_forms_for_received_messages_match_the_array_forms(vec: np.ndarray, euler: np.ndarray) -> None:
    assert frames.enu_from_ned_floats(*vec.tolist()) == tuple(frames.ned_to_enu(vec).tolist())
    assert frames.euler_paper_from_ned_floats(*euler.tolist()) == tuple(
        frames.euler_paper_from_ned(euler).tolist()
    )


# Quaternions of any norm (not only unit ones) and thrusts on both sides of [0, 1], with the
# values where the float and array forms could part: signed zeros, NaN, the clip bounds.
# (Components below 1e-100 would underflow the norm to zero, which both forms refuse differently.)
COMPONENT = st.floats(-2.0, 2.0, allow_nan=False).filter(lambda c: c == 0.0 or abs(c) > 1e-100)
QUATERNIONS = st.tuples(COMPONENT, COMPONENT, COMPONENT, COMPONENT).filter(any)
THRUST = st.one_of(
    st.floats(-2.0, 2.0), st.sampled_from([-0.0, 0.0, 1.0, math.nan, math.inf, -math.inf]), st.integers(-2, 2)
)


def same_floats(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Bit for bit: equal values, equal signs of zero, NaN where the other has NaN."""
    return np.array_equal(np.array(a).view(np.int64), np.array(b).view(np.int64))


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(THRUST, st.floats(0.1, 100.0))
def test_one_thrust_scales_with_floats_exactly_like_an_array(normalised: float, max_thrust_n: float) -> None:
    one = (float(frames.thrust_newtons(normalised, max_thrust_n)),)
    in_array = frames.thrust_newtons(np.array([normalised]), max_thrust_n)
    assert same_floats(one, (float(in_array[0]),))
    assert same_floats(one, (float(frames.thrust_newtons(np.asarray(float(normalised)), max_thrust_n)),))


def test_one_thrust_of_minus_zero_keeps_the_sign_the_array_form_gives() -> None:
    array_form = float(frames.thrust_newtons(np.array([-0.0]), 10.0)[0])
    assert same_floats((float(frames.thrust_newtons(-0.0, 10.0)),), (array_form,))


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(QUATERNIONS)
def test_one_quaternion_with_floats_converts_like_a_swarm_with_numpy(q: tuple[float, ...]) -> None:
    """The setpoint's float path and the numpy path are two codings of one map: equal to rounding."""
    one = frames.euler_from_quaternion_floats(*q)
    many = frames.euler_from_quaternion(np.array([q, q]))[1]
    assert angle_error(np.array(one), many) < 1e-12
    assert same_floats(one, tuple(frames.euler_from_quaternion(list(q)).tolist()))
    assert same_floats(
        frames.euler_paper_from_quaternion_ned_floats(*q),
        tuple(frames.euler_paper_from_quaternion_ned(np.array(q)).tolist()),
    )


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(ANGLE, st.sampled_from([-1.0, 1.0]), ANGLE)
def test_one_quaternion_at_gimbal_lock_wraps_yaw_like_the_array_form(
    roll: float, sign: float, yaw: float
) -> None:
    q = tuple(frames.quaternion_from_euler([roll, sign * math.pi / 2.0, yaw]).tolist())
    one = frames.euler_from_quaternion_floats(*q)
    assert one[0] == 0.0 and one[1] == sign * math.pi / 2.0
    norm = math.sqrt(sum(c * c for c in q))
    assert same_floats((one[2],), (float(frames.wrap_angle(2.0 * math.atan2(q[3] / norm, q[0] / norm))),))


def test_one_zero_quaternion_is_refused_by_the_float_path_too() -> None:
    with pytest.raises(ValueError, match="zero-norm"):
        frames.euler_from_quaternion_floats(0.0, 0.0, 0.0, 0.0)


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(
    st.tuples(*[st.one_of(COMPONENT, st.sampled_from([math.nan, math.inf, -0.0]))] * 4),
    st.sampled_from([1e-3, 1e-9, 0.5]),
)
def test_one_quaternion_as_a_list_is_checked_like_an_array(q: tuple[float, ...], tolerance: float) -> None:
    expected = frames.is_unit_quaternion(np.array(q), tolerance)
    assert frames.is_unit_quaternion(list(q), tolerance) is expected
    assert frames.is_unit_quaternion(q, tolerance) is expected
    norm = float(np.linalg.norm(q))
    if math.isfinite(norm) and abs(abs(norm - 1.0) - tolerance) > 1e-12:  # away from the boundary
        assert frames.is_unit_quaternion(np.array([q]), tolerance) is expected


def test_unit_quaternion_check_takes_the_array_path_for_other_shapes() -> None:
    assert frames.is_unit_quaternion([[1.0, 0.0], [0.0, 0.0]])
    assert not frames.is_unit_quaternion([1.0, 0.0, 0.0, math.nan])
