"""Wind: gust profiles, Dryden turbulence statistics, per-vehicle streams and determinism."""

from __future__ import annotations

import numpy as np
import pytest

from protocols.world import Gust, Turbulence, Wind
from sitl.core.wind import WindField, dryden_tones, gust_velocity


def _field(wind: Wind, count: int, seed: int = 5) -> WindField:
    rng = np.random.default_rng(seed)
    shared = rng.spawn(1)[0]
    return WindField(wind, rng.spawn(count), shared)


def _at(field: WindField, t_s: float, count: int, pos: np.ndarray | None = None) -> np.ndarray:
    return field.velocity(round(t_s * 1e6), np.zeros((3, count)) if pos is None else pos)


@pytest.mark.parametrize(
    ("shape", "quarter", "middle"),
    [("half_sine", np.sin(np.pi / 4), 1.0), ("one_minus_cosine", 0.5, 1.0), ("step", 1.0, 1.0)],
)
def test_gust_shapes(shape: str, quarter: float, middle: float) -> None:
    gust = Gust(start_s=20.0, end_s=25.0, peak_mps=(1.0, -1.0, 0.5), shape=shape)
    np.testing.assert_allclose(gust_velocity(gust, 19.99), 0.0)
    np.testing.assert_allclose(gust_velocity(gust, 25.0), 0.0)
    np.testing.assert_allclose(gust_velocity(gust, 21.25), quarter * np.array([1.0, -1.0, 0.5]), atol=1e-12)
    np.testing.assert_allclose(gust_velocity(gust, 22.5), middle * np.array([1.0, -1.0, 0.5]), atol=1e-12)


def test_the_papers_gust_adds_to_the_constant_wind_for_every_vehicle() -> None:
    wind = Wind(
        constant_mps=(0.5, 0.0, 0.0), gusts=[Gust(start_s=20.0, end_s=25.0, peak_mps=(1.0, 1.0, 1.0))]
    )
    field = _field(wind, 3)
    np.testing.assert_allclose(_at(field, 10.0, 3), [[0.5] * 3, [0.0] * 3, [0.0] * 3])
    np.testing.assert_allclose(_at(field, 22.5, 3), [[1.5] * 3, [1.0] * 3, [1.0] * 3])
    assert not field.is_constant


def test_dryden_tones_carry_the_configured_variance() -> None:
    turbulence = Turbulence(intensity_mps=(1.0, 0.5, 0.2), length_scale_m=(100.0, 100.0, 30.0))
    _, amplitudes = dryden_tones(turbulence)
    variance = (amplitudes**2).sum(axis=1) / 2.0
    np.testing.assert_allclose(variance, np.array([1.0, 0.25, 0.04]), rtol=0.02)


def test_per_vehicle_turbulence_has_the_intensity_across_the_fleet_and_differs_per_vehicle() -> None:
    count = 4000
    wind = Wind(turbulence=Turbulence(intensity_mps=(1.0, 0.5, 0.2)))
    samples = _at(_field(wind, count), 3.0, count)
    np.testing.assert_allclose(samples.std(axis=1), [1.0, 0.5, 0.2], rtol=0.06)
    np.testing.assert_allclose(samples.mean(axis=1), 0.0, atol=0.05)
    assert np.unique(samples[0]).size == count


def test_turbulence_is_correlated_over_its_time_scale() -> None:
    """Dryden: the longitudinal autocorrelation at lag τ is exp(−V τ / L)."""
    count = 4000
    turbulence = Turbulence(
        intensity_mps=(1.0, 1.0, 1.0), length_scale_m=(50.0, 50.0, 50.0), reference_speed_mps=10.0
    )
    field = _field(Wind(turbulence=turbulence), count)
    a, b = _at(field, 7.0, count)[0], _at(field, 12.0, count)[0]  # lag 5 s = one time scale L/V
    assert np.corrcoef(a, b)[0, 1] == pytest.approx(np.exp(-1.0), abs=0.06)


def test_the_same_seed_gives_the_same_wind_in_any_sampling_order() -> None:
    wind = Wind(turbulence=Turbulence(intensity_mps=(1.0, 1.0, 0.5)))
    first, second = _field(wind, 3, seed=9), _field(wind, 3, seed=9)
    later = _at(first, 4.0, 3)
    _at(second, 1.0, 3)
    np.testing.assert_array_equal(_at(second, 4.0, 3), later)
    assert not np.array_equal(_at(_field(wind, 3, seed=10), 4.0, 3), later)


def test_a_vehicles_turbulence_does_not_depend_on_the_fleet_size() -> None:
    wind = Wind(turbulence=Turbulence(intensity_mps=(1.0, 1.0, 0.5)))
    np.testing.assert_array_equal(_at(_field(wind, 2), 3.0, 2)[:, 1], _at(_field(wind, 7), 3.0, 7)[:, 1])


def test_a_shared_field_reaches_downwind_vehicles_later() -> None:
    turbulence = Turbulence(intensity_mps=(1.0, 1.0, 1.0), reference_speed_mps=5.0, per_vehicle=False)
    field = _field(Wind(constant_mps=(2.0, 0.0, 0.0), turbulence=turbulence), 2)
    pos = np.array([[0.0, 10.0], [0.0, 0.0], [5.0, 5.0]])  # the second is 10 m downwind: 2 s later
    now = _at(field, 6.0, 2, pos)
    np.testing.assert_allclose(_at(field, 8.0, 2, pos)[:, 1], now[:, 0], atol=1e-12)
