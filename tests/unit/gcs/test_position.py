"""Position backstepping (Eq. 24): Lyapunov decrease of Eq. 15 and tracking of a double integrator."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.core.gains import PositionGains
from gcs.core.position import backstepping_acceleration, backstepping_errors, backstepping_lyapunov
from gcs.core.reference import ReferenceSample

GAINS = PositionGains()
value = st.floats(-20.0, 20.0, allow_nan=False)
vec3 = st.tuples(value, value, value).map(np.array)


@given(pos=vec3, vel=vec3, ref_pos=vec3, ref_vel=vec3, ref_acc=vec3)
def test_lyapunov_derivative_is_negative_definite(pos, vel, ref_pos, ref_vel, ref_acc) -> None:
    """With ẍ = a, V̇ = e_p ė_p + e_v ė_v equals −k_p e_p² − k_v e_v² on every axis (Eq. 15–24)."""
    reference = ReferenceSample(ref_pos, ref_vel, ref_acc)
    acc = backstepping_acceleration(pos, vel, reference, GAINS)
    e_pos, e_vel = backstepping_errors(pos, vel, reference, GAINS)
    k_p, k_v = GAINS.position_gains(), GAINS.velocity_gains()
    de_pos = ref_vel - vel
    de_vel = ref_acc - acc + k_p * de_pos
    v_dot = e_pos * de_pos + e_vel * de_vel
    np.testing.assert_allclose(v_dot, -k_p * e_pos**2 - k_v * e_vel**2, rtol=1e-9, atol=1e-6)


def test_on_the_reference_it_feeds_the_reference_acceleration_forward() -> None:
    reference = ReferenceSample(
        np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3]), np.array([0.4, -0.5, 0.6])
    )
    acc = backstepping_acceleration(reference.pos_enu_m, reference.vel_enu_mps, reference, GAINS)
    np.testing.assert_allclose(acc, reference.acc_enu_mps2)


def test_lyapunov_function_is_half_sum_of_squares() -> None:
    np.testing.assert_allclose(backstepping_lyapunov([1.0, -2.0, 0.0], [0.0, 1.0, 3.0]), [0.5, 2.5, 4.5])


def _fly_double_integrator(reference_at, t_end: float, dt: float = 1e-3) -> tuple[np.ndarray, list[float]]:
    pos, vel = np.zeros(3), np.zeros(3)
    lyapunov = []
    for t in np.arange(0.0, t_end, dt):
        reference = reference_at(t)
        e_pos, e_vel = backstepping_errors(pos, vel, reference, GAINS)
        lyapunov.append(float(backstepping_lyapunov(e_pos, e_vel).sum()))
        acc = backstepping_acceleration(pos, vel, reference, GAINS)
        vel = vel + acc * dt
        pos = pos + vel * dt
    return pos - reference_at(t_end).pos_enu_m, lyapunov


def test_double_integrator_tracks_a_step_with_decreasing_lyapunov() -> None:
    target = np.array([2.0, -1.0, 3.0])
    error, lyapunov = _fly_double_integrator(lambda t: ReferenceSample(target, np.zeros(3), np.zeros(3)), 8.0)
    assert np.linalg.norm(error) < 1e-3
    assert np.all(np.diff(lyapunov) <= 1e-12)


@pytest.mark.parametrize("speed", [0.5, 2.0])
def test_double_integrator_tracks_a_ramp_without_lag(speed: float) -> None:
    direction = np.array([0.6, 0.8, 0.0])
    error, _ = _fly_double_integrator(
        lambda t: ReferenceSample(direction * speed * t, direction * speed, np.zeros(3)), 10.0
    )
    assert np.linalg.norm(error) < 1e-3


@pytest.mark.parametrize("field", ["k7", "k8", "k9", "k10", "k11", "k12"])
def test_non_positive_gain_is_refused(field: str) -> None:
    with pytest.raises(ValueError, match=field):
        PositionGains(**{field: 0.0})
