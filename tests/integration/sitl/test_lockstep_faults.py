"""Lockstep with faults: a vehicle that leaves GUIDED mid-step, and a vehicle whose radio dies."""

from __future__ import annotations

import select
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import PARAM_MASS_KG, CopterMode
from tests.integration.sitl.conftest import TIMEOUT_S, arm_guided, read_param, tcp_client, wait_for

pytestmark = pytest.mark.integration

_IGNORE_RATES = 0b0000_0111
_LEVEL = [1.0, 0.0, 0.0, 0.0]
_HOVER = 0.33  # about the hover thrust; the vehicles only need to stay in offboard control
_GRACE_S = 600.0  # far longer than any test: every advance below must come from the clock's rules


@pytest.fixture
def connect() -> Iterator[Callable[[Any, int], Any]]:
    """``connect(running, index)``: a TCP client of that vehicle, closed after the test."""
    links: list[Any] = []

    def open_link(running: Any, index: int) -> Any:
        links.append(tcp_client(running, index))
        return links[-1]

    yield open_link
    for link in links:
        link.close()


def _answer(link: Any, sysid: int, time_boot_ms: int) -> None:
    link.mav.set_attitude_target_send(time_boot_ms, sysid, 1, _IGNORE_RATES, _LEVEL, 0.0, 0.0, 0.0, _HOVER)


def _serve(links: list[Any], answered: list[int], until: Callable[[], bool]) -> None:
    """Answer every link's newest LOCAL_POSITION_NED until ``until()``; ``answered`` holds the echoes.

    All links are served together (a link waiting for the next step while another vehicle has not
    answered the current one would wait forever), each answering only a step newer than its last.
    """
    deadline = time.monotonic() + TIMEOUT_S
    while not until():
        assert time.monotonic() < deadline, "the clock did not get there in time"
        select.select([link.port for link in links], [], [], 0.05)
        for sysid, link in enumerate(links, start=1):
            newest_ms = answered[sysid - 1]
            while (position := link.recv_match(type="LOCAL_POSITION_NED", blocking=False)) is not None:
                newest_ms = max(newest_ms, position.time_boot_ms)
            if newest_ms > answered[sysid - 1]:
                _answer(link, sysid, newest_ms)
                answered[sysid - 1] = newest_ms


def _fly_offboard(sim: Any, links: list[Any]) -> list[int]:
    """Arm every link's vehicle in GUIDED and answer steps until all gate the clock; the echoes."""
    for sysid, link in enumerate(links, start=1):
        arm_guided(link, sysid)
    answered = [-1] * len(links)
    _serve(links, answered, lambda: all(sim.offboard))
    return answered


def test_a_vehicle_switched_to_land_mid_step_stops_gating_the_clock_at_once(
    sitl_factory: Any, connect: Any
) -> None:
    running = sitl_factory(2, grace_s=_GRACE_S, speedup=10.0)
    sim = running.sim
    links = [connect(running, 0), connect(running, 1)]
    answered = _fly_offboard(sim, links)
    # Only vehicle 1 answers now, so the clock comes to hold at a step vehicle 2 has not answered.
    own = answered[:1]
    _serve(links[:1], own, lambda: own[0] > answered[1] and sim.fleet.time_us // 1000 == own[0])
    held_ms = own[0]
    assert sim.offboard == [True, True]
    links[1].mav.command_long_send(
        2,
        1,
        mavlink.MAV_CMD_DO_SET_MODE,
        0,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        CopterMode.LAND,
        0,
        0,
        0,
        0,
        0,
    )
    ack = wait_for(links[1], "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    # Without the recheck the clock would wait out the 600 s grace period here.
    position = wait_for(
        links[0], "LOCAL_POSITION_NED", lambda m: m.time_boot_ms > held_ms, timeout_s=TIMEOUT_S
    )
    assert position.time_boot_ms == held_ms + 20
    assert sim.offboard == [True, False]
    assert sim.lagging == []


def test_a_silenced_vehicle_goes_quiet_ignores_input_keeps_flying_and_never_gates(
    sitl_factory: Any, connect: Any
) -> None:
    # Before offboard control the clock follows the wall clock (here at 2x): time enough to start.
    silent_from_ms = 20_000
    running = sitl_factory(2, grace_s=_GRACE_S, speedup=2.0, silence={2: silent_from_ms * 1000})
    sim = running.sim
    links = [connect(running, 0), connect(running, 1)]
    answered = _fly_offboard(sim, links)
    assert max(answered) < silent_from_ms, "the vehicles took too long to reach offboard control"
    # Both answer until vehicle 2's radio dies, and vehicle 1 alone one simulated second more:
    # without a grace wait, or each step would take 600 s.
    _serve(links, answered, lambda: answered[0] >= silent_from_ms + 1000)
    assert sim.silent == [1]
    # What vehicle 2 sent stopped at its silence time.
    assert answered[1] < silent_from_ms
    heard = []
    while (message := links[1].recv_match(blocking=False)) is not None:
        heard.append(message)
    assert all(getattr(m, "time_boot_ms", 0) < silent_from_ms for m in heard)
    # It ignores what it receives: a request gets no answer and is not even decoded.
    decoded = running.counters(1).messages
    links[1].mav.param_request_read_send(2, 1, PARAM_MASS_KG.encode("ascii"), -1)
    read_param(links[0], 1, PARAM_MASS_KG)  # vehicle 1's answer comes after vehicle 2's bytes were read
    assert running.counters(1).messages == decoded
    assert links[1].recv_match(blocking=False) is None
    # Its autopilot kept running without setpoints: the failsafe took it out of offboard control.
    assert sim.fleet.time_us >= (silent_from_ms + 1000) * 1000
    assert sim.offboard == [True, False]
