"""The multi-host lab's delay line (``tests/integration/netns/delay_link.py``): what it promises a
frame, on a simulated clock. Its real path (TAP devices between namespaces) is tested by
``tests/integration/netns/test_delay_link.py``."""

from __future__ import annotations

import random

import pytest

from tests.integration.netns.delay_link import QUEUE_LIMIT, DelayLine, LinkDelay


def _arrivals(rng: random.Random, count: int) -> list[float]:
    """Arrival times (s) in bursts and gaps, as a TCP flow's segments and ACKs come."""
    t, times = 0.0, []
    for _ in range(count):
        t += rng.choice([0.0, 0.0001, 0.001, 0.02, 0.2]) * rng.random()
        times.append(t)
    return times


@pytest.mark.parametrize(("delay_ms", "jitter_ms"), [(0.0, 0.0), (10.0, 0.0), (50.0, 12.5), (100.0, 100.0)])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_every_frame_comes_once_in_order_and_never_before_its_time(
    delay_ms: float, jitter_ms: float, seed: int
) -> None:
    rng = random.Random(seed)
    line = DelayLine(LinkDelay(delay_ms, jitter_ms), random.Random(seed))
    arrivals = _arrivals(rng, 2000)
    released: dict[int, float] = {}
    delivered: list[tuple[int, float]] = []
    now_s, pending = 0.0, list(enumerate(arrivals))
    while pending or line.next_release_s() is not None:
        now_s += rng.random() * 0.01  # the process wakes at arbitrary times
        while pending and pending[0][1] <= now_s:
            index, arrival_s = pending.pop(0)
            release_s = line.push(index.to_bytes(4, "big"), arrival_s)
            assert release_s is not None
            released[index] = release_s
        delivered += [(int.from_bytes(frame, "big"), now_s) for frame in line.due(now_s)]
    assert [index for index, _ in delivered] == list(range(len(arrivals)))  # all, once, in order
    low_s, high_s = (delay_ms - jitter_ms) * 1e-3, (delay_ms + jitter_ms) * 1e-3
    latest_due_s = float("-inf")
    for index, out_s in delivered:
        assert out_s >= released[index] >= arrivals[index] + low_s - 1e-12
        # held past its own draw only behind an earlier frame's draw, never beyond it
        latest_due_s = max(latest_due_s, arrivals[index] + high_s)
        assert released[index] <= latest_due_s + 1e-12


def test_without_jitter_a_frame_is_due_exactly_the_delay_after_it_came() -> None:
    line = DelayLine(LinkDelay(25.0), random.Random(0))
    assert line.push(b"a", 1.0) == pytest.approx(1.025)
    assert line.due(1.0249) == []
    assert line.due(1.025) == [b"a"]
    assert line.next_release_s() is None


def test_a_full_queue_drops_and_counts() -> None:
    line = DelayLine(LinkDelay(1000.0), random.Random(0))
    for _ in range(QUEUE_LIMIT):
        assert line.push(b"x", 0.0) is not None
    assert line.push(b"y", 0.0) is None
    assert line.dropped == 1


def test_the_same_seed_draws_the_same_delays() -> None:
    def releases(seed: int) -> list[float | None]:
        line = DelayLine(LinkDelay(50.0, 25.0), random.Random(seed))
        return [line.push(b"", i * 0.1) for i in range(50)]

    assert releases(7) == releases(7)
    assert releases(7) != releases(8)


@pytest.mark.parametrize(("delay_ms", "jitter_ms"), [(10.0, 11.0), (10.0, -1.0), (-5.0, 0.0)])
def test_a_jitter_outside_0_to_the_delay_is_refused(delay_ms: float, jitter_ms: float) -> None:
    with pytest.raises(ValueError, match="jitter"):
        LinkDelay(delay_ms, jitter_ms)
