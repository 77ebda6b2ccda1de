"""The lower-envelope clock fit: a vehicle's boot clock placed on the swarm clock despite delays."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.results.clock_fit import ClockMap, fit_clock_map, window_minima

RATE_HZ = 50


def _samples(
    rng: np.random.Generator, *, offset_us: float, drift: float, duration_s: float, mean_delay_us: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vehicle stamps at 50 Hz (whole milliseconds), their arrival on the swarm clock, and the swarm time
    they were taken at.

    The vehicle samples at true swarm time ``t``; its clock reads ``(t - offset) / (1 + drift)``
    (its time_boot_ms truncated to the millisecond); the sample arrives 1 ms plus an exponential
    delay later.
    """
    true_us = np.arange(round(duration_s * RATE_HZ)) * (1e6 / RATE_HZ) + 123_456.0
    stamp_us = np.floor((true_us - offset_us) / (1.0 + drift) / 1000.0).astype(np.int64) * 1000
    arrival_us = true_us + 1000.0 + rng.exponential(mean_delay_us, true_us.size)
    return stamp_us, np.round(arrival_us).astype(np.int64), true_us


@settings(max_examples=30, deadline=None)
@given(
    offset_s=st.floats(-1e5, 1e5),
    drift_ppm=st.floats(-200.0, 200.0),
    duration_s=st.floats(10.0, 600.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_offset_and_drift_are_recovered_under_jitter(
    offset_s: float, drift_ppm: float, duration_s: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    offset_us, drift = offset_s * 1e6, drift_ppm * 1e-6
    stamp_us, arrival_us, true_us = _samples(
        rng, offset_us=offset_us, drift=drift, duration_s=duration_s, mean_delay_us=5000.0
    )
    error_us = fit_clock_map(stamp_us, arrival_us).swarm_us(stamp_us) - true_us
    # The fixed 1 ms latency stays in the offset; the stamps' truncation to the millisecond makes up
    # to a millisecond either way, and what is left anywhere in the log, the drift's share included,
    # is a fraction of one (a drift wrong by 100 ppm would be 60 ms at the end of a 10-minute log).
    assert np.all(np.abs(error_us - 1000.0) < 1300.0)


def test_windows_in_which_every_sample_was_late_do_not_move_the_envelope() -> None:
    """A GCS reader stalled for 5 s logs everything late: those windows lie above the envelope."""
    rng = np.random.default_rng(1)
    stamp_us, arrival_us, _ = _samples(
        rng, offset_us=15e6, drift=100e-6, duration_s=60.0, mean_delay_us=2000.0
    )
    stalled = (stamp_us > 20e6) & (stamp_us < 25e6)
    arrival_us[stalled] += 400_000
    clean = fit_clock_map(stamp_us[~stalled], arrival_us[~stalled])
    fitted = fit_clock_map(stamp_us, arrival_us)
    assert fitted.drift == pytest.approx(clean.drift, abs=1e-6)
    np.testing.assert_allclose(fitted.swarm_us(stamp_us), clean.swarm_us(stamp_us), atol=100.0)


def test_one_window_is_a_constant_offset_and_no_samples_is_an_error() -> None:
    fitted = fit_clock_map([1000, 2000, 3000], [5000, 5800, 7100])
    assert fitted == ClockMap(anchor_us=2000.0, offset_us=3800.0, drift=0.0)
    with pytest.raises(ValueError, match="no samples"):
        fit_clock_map([], [])


def test_window_minima_take_the_least_lag_of_each_window_in_any_sample_order() -> None:
    stamps = np.array([2_500_000, 100, 1_000_000, 2_100_000, 4_000_100])
    lags = np.array([30, 50, 20, 10, 70])
    x, y = window_minima(stamps, stamps + lags, window_us=2_000_000)
    assert x.tolist() == [1_000_000, 2_100_000, 4_000_100]
    assert y.tolist() == [20, 10, 70]


def test_the_line_lies_below_every_window_minimum_and_touches_two() -> None:
    rng = np.random.default_rng(3)
    stamp_us, arrival_us, _ = _samples(
        rng, offset_us=-2e6, drift=-50e-6, duration_s=120.0, mean_delay_us=8000.0
    )
    fitted = fit_clock_map(stamp_us, arrival_us)
    x, y = window_minima(stamp_us, arrival_us)
    gap_us = y - (fitted.swarm_us(x) - x)
    assert gap_us.min() > -1e-6
    assert np.sum(np.abs(gap_us) < 1e-6) >= 2
