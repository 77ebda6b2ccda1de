"""Metrics on synthetic trajectories whose answers are known analytically."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.core import metrics
from protocols.world import Circle, Segment
from tests.unit.gcs import results_synthetic as synthetic

RATE_HZ = 50
DT = 1.0 / RATE_HZ
IDS = (1, 2, 3, 4)


def _grid(duration_s: float) -> np.ndarray:
    return np.arange(round(duration_s * RATE_HZ) + 1) / RATE_HZ


def _track(position, duration_s: float = 20.0, yaw=lambda sysid, t: 0.0, ids=IDS) -> metrics.SwarmTrack:
    t = _grid(duration_s)
    pos = np.array([[position(s, tk) for tk in t] for s in ids])
    yaw_rad = np.array([[yaw(s, tk) for tk in t] for s in ids])
    return metrics.SwarmTrack(t, tuple(ids), pos, yaw_rad)


def _epoch(t_s: float, offsets: dict, epoch: int = 0, formation: str = "diamond", **kw) -> metrics.Epoch:
    team_of = kw.pop("team_of", dict.fromkeys((1, *offsets), 0))
    leaders = kw.pop("leader_of_team", {0: 1})
    return metrics.Epoch(t_s, epoch, formation, {1: (0.0, 0.0, 0.0), **offsets}, team_of, leaders, **kw)


DIAMOND = _epoch(0.0, synthetic.OFFSETS)


def test_exponentially_decaying_error_converges_when_it_crosses_the_threshold() -> None:
    errors = metrics.formation_errors(_track(synthetic.diamond), [DIAMOND], rotate_with_heading=False)
    assert np.isnan(errors.error_enu_m[0]).all()  # the leader has no formation error
    np.testing.assert_allclose(
        errors.error_enu_m[1:, :, 0],
        np.broadcast_to(synthetic.E0_M * np.exp(-errors.t_s / synthetic.TAU_S), (3, errors.t_s.size)),
        rtol=1e-9,
    )
    result = metrics.convergence(errors, 0.0, 20.0)
    expected = synthetic.EXPECTED_CONVERGENCE_S
    assert expected < result.convergence_time_s <= expected + DT
    t = _grid(20.0)
    steady = synthetic.E0_M * np.exp(-t[(t >= result.converged_at_s) & (t < 20.0)] / synthetic.TAU_S)
    assert result.steady.rms_m == pytest.approx(math.sqrt(np.mean(steady**2)))
    assert result.steady.rms_axis_m[0] == pytest.approx(result.steady.rms_m)
    assert result.steady.rms_axis_m[1:] == (0.0, 0.0)
    assert result.steady.peak_m == pytest.approx(steady[0])
    assert result.steady.peak_m < metrics.CONVERGENCE_THRESHOLD_M


def test_error_that_never_settles_has_no_convergence_but_steady_figures_of_its_second_half() -> None:
    errors = metrics.formation_errors(_track(synthetic.diamond), [DIAMOND], rotate_with_heading=False)
    result = metrics.convergence(errors, 0.0, 3.0)
    assert (result.converged_at_s, result.convergence_time_s) == (None, None)
    # Not converged, the figures are those of [1.5, 3.0) s: the error at 1.5 s is the peak.
    assert result.steady.peak_m == pytest.approx(synthetic.E0_M * math.exp(-1.5 / synthetic.TAU_S))


def _excursion(t0: float, t1: float, size_m: float = 0.3):
    """Followers exactly on their slots, except for an error of ``size_m`` on x during [t0, t1)."""

    def position(sysid: int, t: float) -> np.ndarray:
        slot = synthetic.leader_position(t) + np.asarray(synthetic.OFFSETS.get(sysid, (0.0, 0.0, 0.0)))
        return slot + (np.array([size_m, 0.0, 0.0]) if sysid != 1 and t0 <= t < t1 else 0.0)

    return position


def test_one_late_excursion_does_not_move_the_convergence_it_shows_in_the_steady_peak() -> None:
    """Formed at 1 s, one 0.3 m excursion at 15 s: converged at 1 s (it used to read 15.5 s)."""
    errors = metrics.formation_errors(_track(_excursion(0.0, 1.0)), [DIAMOND], False)
    late = metrics.formation_errors(
        _track(
            lambda s, t: _excursion(0.0, 1.0)(s, t) + _excursion(15.0, 15.5)(s, t) - _excursion(0, 0)(s, t)
        ),
        [DIAMOND],
        False,
    )
    assert metrics.convergence(errors, 0.0, 20.0).converged_at_s == pytest.approx(1.0)
    result = metrics.convergence(late, 0.0, 20.0)
    assert result.converged_at_s == pytest.approx(1.0)
    assert result.steady.peak_m == pytest.approx(0.3)


def test_a_dip_shorter_than_the_hold_is_no_convergence() -> None:
    """Below the threshold from 1 s to 2 s only (less than the hold), then for good from 3 s."""
    position = _excursion(0.0, 1.0)
    again = _excursion(2.0, 3.0)
    errors = metrics.formation_errors(
        _track(lambda s, t: position(s, t) + again(s, t) - _excursion(0, 0)(s, t)), [DIAMOND], False
    )
    assert metrics.convergence(errors, 0.0, 20.0).converged_at_s == pytest.approx(3.0)


def test_settling_searched_from_lift_off_is_never_before_it() -> None:
    """Vehicles standing on their slots from the start: formed at lift-off (2 s), not at 0 s."""
    errors = metrics.formation_errors(_track(_excursion(0.0, 0.0)), [DIAMOND], False)
    result = metrics.convergence(errors, 0.0, 20.0, search_from_s=2.0)
    assert result.converged_at_s == pytest.approx(2.0)
    assert result.convergence_time_s == pytest.approx(2.0)


def test_worst_between_names_the_vehicle_and_the_time() -> None:
    errors = metrics.formation_errors(_track(_excursion(15.0, 15.5)), [DIAMOND], False)
    worst = metrics.worst_between(errors, 10.0, 20.0)
    assert (worst.error_m, worst.t_s, worst.sysid) == (pytest.approx(0.3), pytest.approx(15.0), 2)
    assert metrics.worst_between(errors, 16.0, 20.0).error_m == pytest.approx(0.0)


def test_separation_and_clearance_breaches_are_stretches_per_pair_and_vehicle() -> None:
    def position(sysid: int, t: float) -> np.ndarray:
        x = {1: 0.0, 2: 2.0 - (1.5 if 5.0 <= t < 7.0 else 0.0)}[sysid]
        return np.array([x, 0.0, 5.0])

    track = _track(position, 10.0, ids=(1, 2))
    (breach,) = metrics.separation_breaches(track, 1.0)
    assert (breach.a, breach.b, breach.least_m) == (1, 2, pytest.approx(0.5))
    assert (breach.start_s, breach.end_s) == (pytest.approx(5.0), pytest.approx(7.0 - DT))
    wall = Segment(start_m=(1.0, -5.0), end_m=(1.0, 5.0))  # 1 m from both, but 0.5 m from 2 at 5-7 s
    (near,) = metrics.clearance_breaches(track, [wall], 0.9)
    assert (near.a, near.b, near.least_m, near.start_s) == (2, 0, pytest.approx(0.5), pytest.approx(5.0))
    assert metrics.separation_breaches(track, 0.4) == []


def test_convergence_is_measured_from_each_epoch_start() -> None:
    line = {2: (0.0, -2.0, 0.0), 3: (0.0, -4.0, 0.0), 4: (0.0, -6.0, 0.0)}

    def switching(sysid: int, t: float) -> np.ndarray:
        if t < 10.0 or sysid == 1:
            return synthetic.diamond(sysid, t)
        return synthetic.leader_position(t) + np.asarray(line[sysid]) + synthetic.follower_error(t - 10.0)

    epochs = [DIAMOND, _epoch(10.0, line, epoch=1, formation="line", cause="gap")]
    errors = metrics.formation_errors(_track(switching), epochs, rotate_with_heading=False)
    assert errors.epoch_index[[0, 499, 500, -1]].tolist() == [0, 0, 1, 1]
    second = metrics.convergence(errors, 10.0, 20.0)
    assert (
        synthetic.EXPECTED_CONVERGENCE_S < second.convergence_time_s <= synthetic.EXPECTED_CONVERGENCE_S + DT
    )


@settings(max_examples=40, deadline=None)
@given(
    angle=st.floats(-math.pi, math.pi),
    shift=st.tuples(*[st.floats(-100, 100)] * 3),
    rotate=st.booleans(),
)
def test_formation_error_is_invariant_under_rigid_motions(angle: float, shift: tuple, rotate: bool) -> None:
    """Rotating the whole swarm about z (and every heading with it) and translating it changes no error."""
    rotation = metrics.rotation_z(np.array(angle))
    if not rotate:
        angle, rotation = 0.0, np.eye(3)
    base = _track(synthetic.diamond, duration_s=2.0, yaw=lambda s, t: 0.3 + 0.1 * t)
    moved = metrics.SwarmTrack(
        base.t_s, base.sysids, base.pos_enu_m @ rotation.T + np.asarray(shift), base.yaw_rad + angle
    )
    before = metrics.formation_errors(base, [DIAMOND], rotate_with_heading=True).norm_m
    after = metrics.formation_errors(moved, [DIAMOND], rotate_with_heading=True).norm_m
    np.testing.assert_allclose(after[1:], before[1:], atol=1e-9)


def test_offsets_rotate_with_the_leaders_heading_when_asked() -> None:
    offsets = {2: (1.0, 0.0, 0.0)}
    epoch = _epoch(0.0, offsets)
    # Leader faces north (ψ = π/2): the slot one metre "ahead" is one metre north of it.
    track = _track(
        lambda s, t: np.array([0.0, 1.0, 0.0]) if s == 2 else np.zeros(3),
        1.0,
        lambda s, t: math.pi / 2,
        (1, 2),
    )
    rotating = metrics.formation_errors(track, [epoch], rotate_with_heading=True)
    fixed = metrics.formation_errors(track, [epoch], rotate_with_heading=False)
    np.testing.assert_allclose(rotating.norm_m[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(fixed.norm_m[1], math.sqrt(2.0))


def test_samples_before_the_first_epoch_have_no_error() -> None:
    errors = metrics.formation_errors(_track(synthetic.diamond, 2.0), [_epoch(1.0, synthetic.OFFSETS)], False)
    assert np.isnan(errors.worst_m()[errors.t_s < 1.0]).all()
    assert np.isfinite(errors.worst_m()[errors.t_s >= 1.0]).all()


def test_teams_measure_against_their_own_leader() -> None:
    epoch = _epoch(
        0.0,
        {2: (1.0, 0.0, 0.0), 3: (0.0, 0.0, 0.0), 4: (1.0, 0.0, 0.0)},
        team_of={1: 0, 2: 0, 3: 1, 4: 1},
        leader_of_team={0: 1, 1: 3},
    )
    starts = {1: (0, 0, 0), 2: (1, 0, 0), 3: (10, 0, 0), 4: (11.5, 0, 0)}
    errors = metrics.formation_errors(_track(lambda s, t: np.asarray(starts[s], float), 1.0), [epoch], False)
    np.testing.assert_allclose(errors.norm_m[:, 0], [np.nan, 0.0, np.nan, 0.5])


def test_disturbance_peak_and_recovery_time() -> None:
    """A bump of 0.3 m during a 5–6 s gust that decays exponentially afterwards."""

    def bumped(sysid: int, t: float) -> np.ndarray:
        if sysid == 1:
            return synthetic.leader_position(t)
        bump = 0.3 * math.sin(math.pi * (t - 5.0) / 2.0) if 5.0 <= t <= 6.0 else 0.0
        decay = 0.3 * math.exp(-(t - 6.0) / 0.5) if t > 6.0 else 0.0
        return (
            synthetic.leader_position(t)
            + np.asarray(synthetic.OFFSETS[sysid])
            + np.array([0.0, bump + decay, 0.0])
        )

    errors = metrics.formation_errors(_track(bumped, 12.0), [DIAMOND], False)
    response = metrics.disturbance_response(errors, 5.0, 6.0, 12.0)
    assert response.peak_m == pytest.approx(0.3)
    assert response.peak_t_s == pytest.approx(6.0)
    assert response.peak_axis_m == pytest.approx((0.0, 0.3, 0.0))
    expected = 0.5 * math.log(3.0)
    assert expected < response.recovery_time_s <= expected + DT
    calm = metrics.disturbance_response(errors, 0.0, 1.0, 4.0)
    assert calm.recovery_time_s == 0.0
    assert calm.peak_m == pytest.approx(0.0)


def test_minimum_distance_of_two_vehicles_passing_each_other() -> None:
    track = _track(
        lambda s, t: np.array([t - 5.0, 0.0, 2.0]) if s == 1 else np.array([5.0 - t, 1.5, 2.0]),
        10.0,
        ids=(1, 2),
    )
    closest = metrics.min_vehicle_distance(track)
    assert closest == metrics.Closest(pytest.approx(1.5), pytest.approx(5.0), 1, 2)
    single = _track(lambda s, t: np.zeros(3), 1.0, ids=(1,))
    assert metrics.min_vehicle_distance(single) is None


def test_minimum_obstacle_clearance_along_a_straight_pass() -> None:
    obstacles = [Segment(start_m=(50.0, 50.0), end_m=(60.0, 50.0)), Circle(center_m=(5.0, 0.0), radius_m=1.0)]
    track = _track(lambda s, t: np.array([t, 3.0 + s, 1.0]), 10.0, ids=(1, 2))
    closest = metrics.min_obstacle_clearance(track, obstacles)
    assert (closest.distance_m, closest.t_s, closest.a, closest.b) == (
        pytest.approx(3.0),
        pytest.approx(5.0),
        1,
        1,
    )
    low = [Circle(center_m=(5.0, 0.0), radius_m=1.0, height_m=0.5)]
    assert metrics.min_obstacle_clearance(track, low).distance_m == pytest.approx(math.hypot(3.0, 0.5))
    assert metrics.min_obstacle_clearance(track, []) is None


def test_thrust_impulse_of_constant_motor_outputs() -> None:
    t = _grid(10.0)
    fraction = np.full((t.size, 4), 0.5)
    # u1 = (T_max / 4) Σ (ω/ω_max)² = (8 / 4) · 4 · 0.25 = 2 N, for 10 s.
    assert metrics.thrust_impulse_n_s(t, fraction, max_thrust_n=8.0) == pytest.approx(20.0)
    assert metrics.thrust_impulse_n_s(t[:1], fraction[:1], 8.0) == 0.0


def test_interpolation_keeps_gaps_undefined_and_takes_yaw_the_short_way() -> None:
    grid = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    track = metrics.interpolate_track(
        grid,
        (1, 2),
        times_s=[np.array([0.0, 2.0]), np.array([1.0, 2.0])],
        positions_enu_m=[np.array([[0.0, 0, 0], [2.0, 0, 0]]), np.array([[5.0, 0, 0], [6.0, 0, 0]])],
        yaw_times_s=[np.array([0.0, 2.0]), np.array([1.0, 2.0])],
        yaws_rad=[np.array([math.pi - 0.1, -math.pi + 0.1]), np.array([0.0, 0.0])],
    )
    np.testing.assert_allclose(track.pos_enu_m[0, :, 0], [0.0, 0.5, 1.0, 1.5, 2.0])
    assert np.isnan(track.pos_enu_m[1, :2]).all()
    np.testing.assert_allclose(track.pos_enu_m[1, 2:, 0], [5.0, 5.5, 6.0])
    assert track.yaw_rad[0, 2] == pytest.approx(math.pi)
    assert metrics.position_at(track, 2, 0.7) is None
    np.testing.assert_allclose(metrics.position_at(track, 2, 1.7), [5.5, 0, 0])


def test_path_deviation_is_the_cross_track_distance_to_the_polyline() -> None:
    path = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [0.0, 10.0, 10.0]])  # climb, then north
    points = np.array([[0.5, 0.0, 5.0], [0.0, 5.0, 10.3], [0.0, 12.0, 10.0], [np.nan, 0.0, 0.0]])
    np.testing.assert_allclose(metrics.path_deviation_m(points, path), [0.5, 0.3, 2.0, np.nan])
    np.testing.assert_allclose(metrics.path_deviation_m(points[:1], path[:1]), [math.hypot(0.5, 5.0)])


@settings(max_examples=30, deadline=None)
@given(tau=st.floats(0.2, 3.0), e0=st.floats(0.15, 5.0))
def test_convergence_time_of_any_exponential_decay(tau: float, e0: float) -> None:
    """``e0 exp(−t/τ)`` drops below 0.1 m at ``τ ln(e0 / 0.1)``: found within one sample."""

    def decaying(sysid: int, t: float) -> np.ndarray:
        lead = synthetic.leader_position(t)
        return (
            lead
            if sysid == 1
            else lead + np.asarray(synthetic.OFFSETS[sysid]) + [0.0, 0.0, e0 * math.exp(-t / tau)]
        )

    errors = metrics.formation_errors(_track(decaying, 20.0), [DIAMOND], False)
    expected = tau * math.log(e0 / metrics.CONVERGENCE_THRESHOLD_M)
    assert expected < metrics.convergence(errors, 0.0, 20.0).convergence_time_s <= expected + DT


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(2, 7))
def test_minimum_distance_matches_brute_force(seed: int, count: int) -> None:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-5.0, 5.0, size=(count, 30, 3))
    pos[rng.random(pos.shape[:2]) < 0.1] = np.nan  # missing samples are skipped
    track = metrics.SwarmTrack(np.arange(30) / 50.0, tuple(range(1, count + 1)), pos, np.zeros((count, 30)))
    gaps = np.linalg.norm(pos[:, None] - pos[None, :], axis=-1)
    gaps[np.arange(count), np.arange(count)] = np.inf
    expected = np.nanmin(gaps)
    closest = metrics.min_vehicle_distance(track)
    assert closest.distance_m == pytest.approx(expected)
    a, b = closest.a - 1, closest.b - 1
    assert np.linalg.norm(pos[a, round(closest.t_s * 50)] - pos[b, round(closest.t_s * 50)]) == pytest.approx(
        expected
    )


def test_a_track_slice_keeps_the_half_open_window() -> None:
    track = _track(synthetic.diamond, 2.0)
    part = track.between(0.5, 1.0)
    assert part.t_s[0] == 0.5
    assert part.t_s[-1] == pytest.approx(1.0 - DT)
    assert part.pos_enu_m.shape == (4, part.t_s.size, 3)
    np.testing.assert_array_equal(part.pos_enu_m, track.pos_enu_m[:, 25:50])


def test_slots_before_their_track_are_the_epochs_own_offsets() -> None:
    """A moving epoch's track starts once its transition is over, which may be after the epoch has
    ended (a rotating plan that turns early): before it the slots are ``offsets_enu_m``, not the
    track's first sample (which had turned with the path, 5.6 m away)."""
    track = (np.array([19.0, 19.2]), {2: np.array([[0.0, -4.0, 0.0], [0.0, -4.0, 0.0]])})
    epoch = metrics.Epoch(
        5.0, 0, "v", {1: (0.0, 0.0, 0.0), 2: (-4.0, 0.0, 0.0)}, {1: 0, 2: 0}, {0: 1}, "", track
    )
    slots = epoch.offsets_at(2, np.array([5.0, 12.8, 19.0, 19.1, 30.0]))
    np.testing.assert_array_equal(slots[:2], [[-4.0, 0.0, 0.0]] * 2)
    np.testing.assert_array_equal(slots[2:], [[0.0, -4.0, 0.0]] * 3)


@pytest.mark.parametrize(
    ("start", "end", "converged", "expected"),
    [
        (10.0, 30.0, 13.0, (13.0, 30.0)),  # from convergence
        (10.0, 30.0, None, (20.0, 30.0)),  # a long segment: its second half, past the transition
        (10.0, 18.0, None, (15.0, 18.0)),  # second half would start inside the 5 s transition
        (10.0, 14.0, None, (12.0, 14.0)),  # no longer than its transition: its second half
    ],
)
def test_steady_window_starts_after_the_transition(
    start: float, end: float, converged: float | None, expected: tuple[float, float]
) -> None:
    assert metrics.steady_window(start, end, converged) == expected
