"""The vehicle-clock mapping: jitter, transport delay, offset, drift and reboots (gcs.core.clock_sync)."""

from __future__ import annotations

import random

import pytest

from gcs.core.clock_sync import WINDOW_US, ClockSync

_PERIOD_US = 20_000
_LATENCY_US = 300


def _feed(
    sync: ClockSync, *, offset_us: int, drift: float, samples: int, seed: int, start_us: int = 48_207_000
):
    """Stamps every 20 ms with ±2 ms jitter, arriving after a fixed latency plus random queueing."""
    rng = random.Random(seed)
    stamp = start_us
    for k in range(samples):
        stamp = start_us + k * _PERIOD_US + rng.randint(-2000, 2000)
        true_swarm = stamp + offset_us + drift * stamp
        sync.update(stamp, round(true_swarm + _LATENCY_US + rng.expovariate(1 / 4000)))
    return stamp


def test_nothing_is_known_before_the_first_sample() -> None:
    with pytest.raises(ValueError, match="no sample"):
        ClockSync().to_swarm_us(0)


@pytest.mark.parametrize("offset_us", [-15_000_000, 0, 300_000, 15_000_000])
def test_the_offset_is_found_to_the_link_latency_despite_jitter_and_queueing(offset_us: int) -> None:
    sync = ClockSync()
    stamp = _feed(sync, offset_us=offset_us, drift=0.0, samples=1500, seed=offset_us & 0xFFFF)
    error_us = sync.to_swarm_us(stamp) - (stamp + offset_us)
    # The lower envelope sits on the fixed latency; queueing of up to tens of ms does not move it.
    assert _LATENCY_US <= error_us <= _LATENCY_US + 500


def test_a_drifting_clock_is_followed() -> None:
    sync = ClockSync()
    stamp = _feed(sync, offset_us=2_000_000, drift=100e-6, samples=4000, seed=7)
    assert sync.drift_ppm() == pytest.approx(100.0, abs=5.0)
    assert abs(sync.to_swarm_us(stamp) - (stamp + 2_000_000 + 100e-6 * stamp) - _LATENCY_US) <= 500


def test_inverse_mapping_round_trips() -> None:
    sync = ClockSync()
    _feed(sync, offset_us=5_000_000, drift=50e-6, samples=2000, seed=3)
    for stamp in (0, 10_000_000, 60_000_000):
        assert abs(sync.to_vehicle_us(sync.to_swarm_us(stamp)) - stamp) <= 1


def test_a_reboot_starts_the_estimate_again() -> None:
    sync = ClockSync()
    _feed(sync, offset_us=1_000_000, drift=0.0, samples=500, seed=1, start_us=600_000_000)
    # The autopilot reboots: its stamps start again from a few seconds, the offset is now different.
    stamp = _feed(sync, offset_us=700_000_000, drift=0.0, samples=500, seed=2, start_us=3_000_000)
    assert abs(sync.to_swarm_us(stamp) - (stamp + 700_000_000)) <= _LATENCY_US + 500


def test_a_late_window_does_not_pull_the_offset() -> None:
    """A whole window of congested samples (every one delayed 50 ms) moves the estimate by little."""
    sync = ClockSync()
    stamp = _feed(sync, offset_us=0, drift=0.0, samples=1000, seed=5)
    for k in range(WINDOW_US // _PERIOD_US + 1):
        s = stamp + (k + 1) * _PERIOD_US
        sync.update(s, s + 50_000)
    assert sync.to_swarm_us(stamp) - stamp <= 20_000
