"""Lockstep: simulated time waits for the offboard vehicle's setpoint echo, one period per answer."""

from __future__ import annotations

from typing import Any

import pytest

from protocols.mavlink_profile import PARAM_MASS_KG
from tests.integration.sitl.conftest import TIMEOUT_S, arm_guided, read_param, tcp_client, wait_for

pytestmark = pytest.mark.integration

_IGNORE_RATES = 0b0000_0111
_LEVEL = [1.0, 0.0, 0.0, 0.0]
_CONTROL_PERIOD_MS = 20


def _answer(link: Any, time_boot_ms: int) -> None:
    link.mav.set_attitude_target_send(time_boot_ms, 1, 1, _IGNORE_RATES, _LEVEL, 0.0, 0.0, 0.0, 0.45)


def _round_trips(link: Any, target: int) -> None:
    """Two request/reply round trips: whatever was sent before has been acted on, and a step it
    might have released would have run before the second reply went out."""
    for _ in range(2):
        read_param(link, target, PARAM_MASS_KG)


def test_clock_waits_for_the_echo_and_advances_one_period_per_answer(sitl_factory: Any) -> None:
    # A grace period far longer than the test: any advance must come from an answer.
    running = sitl_factory(2, grace_s=600.0, speedup=10.0)
    sim = running.sim
    link = tcp_client(running, 0)
    idle_link = tcp_client(running, 1)
    arm_guided(link, 1)
    position = wait_for(link, "LOCAL_POSITION_NED")
    while not sim.offboard[0]:  # the first setpoints put vehicle 1 under offboard control
        _answer(link, position.time_boot_ms)
        position = wait_for(link, "LOCAL_POSITION_NED", timeout_s=TIMEOUT_S)
    # Drain to the step the clock is now holding at.
    while position.time_boot_ms != sim.fleet.time_us // 1000:
        position = wait_for(link, "LOCAL_POSITION_NED")
    for _ in range(10):
        held_ms = position.time_boot_ms
        # A stale echo does not count, and the idle vehicle keeps answering while the clock holds.
        _answer(link, held_ms - _CONTROL_PERIOD_MS)
        _round_trips(link, 1)
        _round_trips(idle_link, 2)
        assert sim.fleet.time_us // 1000 == held_ms
        _answer(link, held_ms)
        position = wait_for(link, "LOCAL_POSITION_NED", lambda m, t=held_ms: m.time_boot_ms > t)
        assert position.time_boot_ms == held_ms + _CONTROL_PERIOD_MS
    _round_trips(link, 1)
    assert sim.fleet.time_us // 1000 == position.time_boot_ms
    link.close()
    idle_link.close()
