"""The pacers on a fake wall clock (no sockets), and real-time mode over the wire."""

from __future__ import annotations

import math
from typing import Any

import pytest

from sitl.clock import ClockMode, LockstepPacer, RealTimePacer
from tests.integration.sitl.conftest import arm_guided, newest, tcp_client

_PERIOD_US = 20_000


class FakeWall:
    """A wall clock that moves only when told to."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def test_real_time_pacer_follows_the_wall_clock_times_the_speedup() -> None:
    wall = FakeWall()
    pacer = RealTimePacer(speedup=4.0, wall_s=wall)
    assert pacer.delay_s(0) == 0.0  # the first call anchors
    assert pacer.delay_s(_PERIOD_US) == pytest.approx(0.005)
    wall.now_s += 0.004
    assert pacer.delay_s(_PERIOD_US) == pytest.approx(0.001)
    wall.now_s += 0.010  # behind by a little: run at once, keep the anchor
    assert pacer.delay_s(_PERIOD_US) == 0.0
    assert pacer.delay_s(3 * _PERIOD_US) == pytest.approx(0.001)
    wall.now_s += 10.0  # far behind: re-anchor rather than burst
    assert pacer.delay_s(4 * _PERIOD_US) == 0.0
    assert pacer.delay_s(5 * _PERIOD_US) == pytest.approx(0.005)


def test_lockstep_pacer_waits_for_answers_then_the_grace_period() -> None:
    wall = FakeWall()
    pacer = LockstepPacer(grace_s=0.5, speedup=2.0, wall_s=wall)
    pacer.advanced(0)
    assert pacer.delay_s(0, offboard_waiting=True, all_answered=True) == 0.0
    assert pacer.delay_s(0, offboard_waiting=True, all_answered=False) == pytest.approx(0.5)
    wall.now_s += 0.3
    assert pacer.delay_s(0, offboard_waiting=True, all_answered=False) == pytest.approx(0.2)
    wall.now_s += 0.3
    assert pacer.delay_s(0, offboard_waiting=True, all_answered=False) == 0.0
    pacer.advanced(_PERIOD_US)
    assert pacer.delay_s(_PERIOD_US, offboard_waiting=True, all_answered=False) == pytest.approx(0.5)
    # Nobody offboard: real-time pacing at the speed-up, answers do not matter.
    assert pacer.delay_s(_PERIOD_US, offboard_waiting=False, all_answered=False) == 0.0
    assert pacer.delay_s(2 * _PERIOD_US, offboard_waiting=False, all_answered=True) == pytest.approx(0.01)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan])
def test_pacers_refuse_nonsense(bad: float) -> None:
    with pytest.raises(ValueError, match="positive"):
        RealTimePacer(speedup=bad)
    with pytest.raises(ValueError, match="positive"):
        LockstepPacer(grace_s=bad)


def test_unlimited_speedup_never_waits() -> None:
    pacer = RealTimePacer(speedup=math.inf, wall_s=FakeWall())
    assert [pacer.delay_s(k * _PERIOD_US) for k in range(3)] == [0.0, 0.0, 0.0]


@pytest.mark.integration
def test_real_time_clock_does_not_wait_for_an_offboard_vehicle(sitl_factory: Any) -> None:
    # The grace period would stall lockstep for ten minutes; real time must not care.
    running = sitl_factory(1, clock=ClockMode.REALTIME, speedup=20.0, grace_s=600.0)
    link = tcp_client(running, 0)
    arm_guided(link, 1)
    position = newest(link, "LOCAL_POSITION_NED")
    while not running.sim.offboard[0]:
        link.mav.set_attitude_target_send(position.time_boot_ms, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.3)
        position = newest(link, "LOCAL_POSITION_NED", position.time_boot_ms)
    held_ms = position.time_boot_ms
    later = newest(link, "LOCAL_POSITION_NED", held_ms + 10 * _PERIOD_US // 1000)
    assert later.time_boot_ms > held_ms
    link.close()
