"""Sliding-mode formation law: the reaching condition of Eq. 27 and convergence on the surface."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.core.formation import formation_errors, sliding_mode_acceleration, sliding_surface
from gcs.core.gains import FormationGains
from gcs.core.reference import ReferenceSample

GAINS = FormationGains()
value = st.floats(-20.0, 20.0, allow_nan=False)
vec3 = st.tuples(value, value, value).map(np.array)


@given(pos=vec3, vel=vec3, ref_pos=vec3, ref_vel=vec3, ref_acc=vec3)
def test_surface_dynamics_and_reaching_condition(pos, vel, ref_pos, ref_vel, ref_acc) -> None:
    """With ẍ = a: ṡ = −η sat(s/Φ) − k s, hence s ṡ ≤ −η |s| wherever |s| ≥ Φ (per axis)."""
    reference = ReferenceSample(ref_pos, ref_vel, ref_acc)
    acc = sliding_mode_acceleration(pos, vel, reference, GAINS)
    e, e_dot = formation_errors(pos, vel, reference)
    s = sliding_surface(e, e_dot, GAINS)
    s_dot = (ref_acc - acc) + GAINS.lam * e_dot  # ë + λ ė
    expected = -GAINS.eta * np.clip(s / GAINS.phi, -1.0, 1.0) - GAINS.k * s
    np.testing.assert_allclose(s_dot, expected, rtol=1e-9, atol=1e-6)
    outside = np.abs(s) >= GAINS.phi
    assert np.all(s[outside] * s_dot[outside] <= -GAINS.eta * np.abs(s[outside]) + 1e-9)


def test_on_the_reference_it_feeds_the_consensus_acceleration_forward() -> None:
    reference = ReferenceSample(
        np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, 0.0]), np.array([0.0, 0.3, -0.1])
    )
    acc = sliding_mode_acceleration(reference.pos_enu_m, reference.vel_enu_mps, reference, GAINS)
    np.testing.assert_allclose(acc, reference.acc_enu_mps2)


def test_double_integrator_reaches_the_surface_then_slides_to_zero() -> None:
    dt = 1e-3
    pos, vel = np.array([3.0, -2.0, 1.0]), np.zeros(3)
    reference = ReferenceSample(np.zeros(3), np.zeros(3), np.zeros(3))
    surface = []
    for _ in range(int(6.0 / dt)):
        e, e_dot = formation_errors(pos, vel, reference)
        surface.append(np.abs(sliding_surface(e, e_dot, GAINS)).max())
        vel = vel + sliding_mode_acceleration(pos, vel, reference, GAINS) * dt
        pos = pos + vel * dt
    assert np.linalg.norm(pos) < 1e-3
    assert np.all(np.diff(surface) <= 1e-12)  # |s| never grows: the surface attracts


@pytest.mark.parametrize("field", ["lam", "eta", "k", "phi"])
def test_non_positive_gain_is_refused(field: str) -> None:
    with pytest.raises(ValueError, match=field):
        FormationGains(**{field: -1.0})
