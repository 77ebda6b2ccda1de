"""The time an agent watched, less the stalls of its own loop (gcs.core.stalls)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from gcs.core.stalls import StallLedger

PERIOD_US = 20_000
LOSS_US = 400_000


def _ledger() -> StallLedger:
    return StallLedger(PERIOD_US, min_stall_us=LOSS_US // 4, horizon_us=10 * LOSS_US)


def test_a_half_second_pause_of_the_host_is_not_watched_silence() -> None:
    """The soak's case: every vehicle's newest sample 0.5 s old when the paused agent resumes."""
    ledger = _ledger()
    for t_us in range(0, 1_000_000, PERIOD_US):
        ledger.step(t_us)
    last_sample_us = 980_000
    ledger.step(1_500_000)  # the host paused after step 0.98 s; the loop resumes at 1.5 s
    assert ledger.watched_us(last_sample_us, 1_500_000) == 20_000  # the one period before the pause
    for t_us in range(1_520_000, 1_900_000, PERIOD_US):
        ledger.step(t_us)
    # A vehicle that really went silent at 0.98 s is found once 0.4 s of its silence was watched.
    assert (
        ledger.watched_us(last_sample_us, 1_860_000) < LOSS_US <= ledger.watched_us(last_sample_us, 1_900_000)
    )


def test_a_loaded_host_skipping_a_few_steps_watches_all_of_it() -> None:
    """Jitter below a quarter of vehicle_loss_s is no stall: a slow agent is not slower to notice."""
    ledger = _ledger()
    for t_us in (0, 20_000, 100_000, 120_000, 200_000, 280_000, 360_000, 400_000):
        ledger.step(t_us)
    assert ledger.watched_us(0, 400_000) == 400_000


def test_only_the_part_of_a_stall_inside_the_span_is_taken_off() -> None:
    ledger = _ledger()
    ledger.step(0)
    ledger.step(1_000_000)  # stalled over [20 ms, 1 s]
    ledger.step(1_020_000)
    assert ledger.watched_us(500_000, 1_020_000) == 20_000
    assert ledger.watched_us(1_000_000, 1_020_000) == 20_000


def test_stalls_older_than_the_horizon_are_forgotten() -> None:
    ledger = _ledger()
    ledger.step(0)
    ledger.step(1_000_000)  # stalled over [20 ms, 1 s]
    end_us = 1_000_000 + 10 * LOSS_US + PERIOD_US
    for t_us in range(1_020_000, end_us + 1, PERIOD_US):
        ledger.step(t_us)
    assert ledger.watched_us(0, end_us) == end_us


@given(st.lists(st.integers(min_value=1, max_value=300_000), min_size=1, max_size=60), st.integers(0, 59))
def test_watched_time_is_never_negative_nor_more_than_the_span(gaps: list[int], start_index: int) -> None:
    ledger, t_us, steps = _ledger(), 0, [0]
    ledger.step(0)
    for gap in gaps:
        t_us += gap
        ledger.step(t_us)
        steps.append(t_us)
    since = steps[min(start_index, len(steps) - 1)]
    assert 0 <= ledger.watched_us(since, t_us) <= t_us - since
