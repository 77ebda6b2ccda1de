"""The leader reference: climb, waypoints, descent; smooth (C²), bounded, and startable on the move."""

import numpy as np
import pytest

from gcs.core.reference import LeaderReference, ReferenceProfile

PROFILE = ReferenceProfile(cruise_speed_mps=1.5, climb_speed_mps=1.0, descent_speed_mps=0.5, max_acc_mps2=1.0)
DT = 0.005


def _samples(ref: LeaderReference, t_end: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    times = np.arange(ref.t0_s, t_end, DT)
    samples = [ref.sample(t) for t in times]
    pos = np.array([s.pos_enu_m for s in samples])
    vel = np.array([s.vel_enu_mps for s in samples])
    acc = np.array([s.acc_enu_mps2 for s in samples])
    return times, pos, vel, acc


def test_climbs_first_then_flies_the_waypoints_then_lands() -> None:
    ref = LeaderReference(
        [1.0, 2.0, 0.0],
        [[1.0, 12.0, 10.0], [6.0, 12.0, 10.0]],
        PROFILE,
        t0_s=3.0,
        climb_altitude_m=10.0,
        land_altitude_m=0.0,
    )
    times, pos, vel, _ = _samples(ref, ref.end_s + 1.0)
    np.testing.assert_allclose(pos[0], [1.0, 2.0, 0.0])
    np.testing.assert_allclose(vel[0], 0.0)
    # The climb is vertical: no horizontal motion until 10 m is reached.
    climbing = pos[:, 2] < 10.0 - 1e-9
    first_at_altitude = int(np.argmax(~climbing))
    np.testing.assert_allclose(pos[:first_at_altitude, :2], [[1.0, 2.0]] * first_at_altitude, atol=1e-12)
    # Every waypoint is passed (at rest, the corner is flown rest to rest).
    for waypoint in ([1.0, 12.0, 10.0], [6.0, 12.0, 10.0]):
        nearest = np.min(np.linalg.norm(pos - waypoint, axis=1))
        assert nearest < 1e-3
    np.testing.assert_allclose(ref.sample(ref.end_s + 5.0).pos_enu_m, [6.0, 12.0, 0.0])
    np.testing.assert_allclose(ref.end_pos_enu_m, [6.0, 12.0, 0.0])
    assert times[-1] > ref.end_s


def test_is_smooth_and_bounded() -> None:
    ref = LeaderReference(
        [0.0, 0.0, 0.0], [[0.0, 10.0, 10.0], [3.0, 4.0, 8.0]], PROFILE, climb_altitude_m=10.0
    )
    _, pos, vel, acc = _samples(ref, ref.end_s + 1.0)
    # Derivatives agree with finite differences (C¹ position, C¹ velocity: continuous acceleration).
    np.testing.assert_allclose(np.diff(pos, axis=0) / DT, 0.5 * (vel[1:] + vel[:-1]), atol=1e-4)
    np.testing.assert_allclose(np.diff(vel, axis=0) / DT, 0.5 * (acc[1:] + acc[:-1]), atol=1e-3)
    # The acceleration itself has no jumps (jerk ≤ π A / T with T = 2 v / A).
    max_jerk = np.pi * PROFILE.max_acc_mps2**2 / (2.0 * PROFILE.climb_speed_mps)
    assert np.max(np.linalg.norm(np.diff(acc, axis=0), axis=1)) / DT <= max_jerk * 1.01
    assert np.max(np.linalg.norm(acc, axis=1)) <= PROFILE.max_acc_mps2 + 1e-9
    assert np.max(np.linalg.norm(vel, axis=1)) <= PROFILE.cruise_speed_mps + 1e-9


def test_short_segment_peaks_below_cruise_and_still_arrives() -> None:
    ref = LeaderReference([0.0, 0.0, 5.0], [[0.5, 0.0, 5.0]], PROFILE)
    _, pos, vel, _ = _samples(ref, ref.end_s + 0.5)
    peak = np.max(np.linalg.norm(vel, axis=1))
    assert peak == pytest.approx(np.sqrt(0.5 * 0.5 * PROFILE.max_acc_mps2), rel=1e-3)
    np.testing.assert_allclose(pos[-1], [0.5, 0.0, 5.0], atol=1e-9)


def test_moving_start_is_continuous_and_merges_onto_the_path() -> None:
    start_vel, start_acc = np.array([1.2, -0.4, 0.1]), np.array([0.3, 0.0, -0.2])
    ref = LeaderReference(
        [5.0, 5.0, 10.0],
        [[5.0, 15.0, 10.0]],
        PROFILE,
        t0_s=20.0,
        start_vel_enu_mps=start_vel,
        start_acc_enu_mps2=start_acc,
        blend_s=2.0,
    )
    first = ref.sample(20.0)
    np.testing.assert_allclose(first.pos_enu_m, [5.0, 5.0, 10.0])
    np.testing.assert_allclose(first.vel_enu_mps, start_vel)
    np.testing.assert_allclose(first.acc_enu_mps2, start_acc)
    _, pos, vel, acc = _samples(ref, ref.end_s + 1.0)
    np.testing.assert_allclose(np.diff(pos, axis=0) / DT, 0.5 * (vel[1:] + vel[:-1]), atol=1e-4)
    np.testing.assert_allclose(np.diff(vel, axis=0) / DT, 0.5 * (acc[1:] + acc[:-1]), atol=1e-3)
    after_blend = ref.sample(22.5)
    assert after_blend.pos_enu_m[0] == pytest.approx(5.0)  # back on the straight path x = 5
    np.testing.assert_allclose(pos[-1], [5.0, 15.0, 10.0], atol=1e-9)


def test_start_array_is_copied() -> None:
    start = np.array([0.0, 0.0, 0.0])
    ref = LeaderReference(start, [[0.0, 5.0, 0.0]], PROFILE)
    start[:] = 100.0
    np.testing.assert_allclose(ref.sample(0.0).pos_enu_m, 0.0)


@pytest.mark.parametrize(
    "field", ["cruise_speed_mps", "climb_speed_mps", "descent_speed_mps", "max_acc_mps2"]
)
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan")])
def test_bad_profile_is_refused(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        ReferenceProfile(**{field: value})
