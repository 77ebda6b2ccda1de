"""The step driver: when it begins and finishes steps, and how a loop's end reaches its agent.

The loops here are scripted (a socket pair stands for the vehicle link, a recorder for the
neighbour channel); the real loops run in every mission test.
"""

from __future__ import annotations

import selectors
import socket
import threading
from collections.abc import Callable

import pytest

from gcs.agents.step_driver import StepDriver, StepNeed

WAIT_S = 10.0


class Neighbours:
    """Stands for a neighbour channel: keeps each step's wake-up for the test to fire."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.wakes: list[tuple[int, Callable[[], None]]] = []
        self.registered = threading.Condition(self.lock)

    def notify_when_step(self, t_us: int, wake: Callable[[], None], *, exact: bool = True) -> None:
        assert exact
        with self.lock:
            self.wakes.append((t_us, wake))
            self.registered.notify_all()

    def fire(self, t_us: int, count: int = 1) -> None:
        """Wake step ``t_us`` of ``count`` loops (from this, a foreign, thread) once they wait for it."""
        with self.lock:
            assert self.registered.wait_for(lambda: sum(t == t_us for t, _ in self.wakes) == count, WAIT_S)
            wakes = [w for t, w in self.wakes if t == t_us]
            self.wakes = [(t, w) for t, w in self.wakes if t != t_us]
        for wake in wakes:
            wake()


class ScriptedLoop:
    """A loop of ``steps`` steps; each byte written to ``vehicle`` is the telemetry of the next step."""

    def __init__(self, neighbours: Neighbours, steps: int, *, timeout_s: float = WAIT_S) -> None:
        self.link, self.vehicle = socket.socketpair()
        self.link.setblocking(False)
        self.neighbours, self.steps, self.timeout_s = neighbours, steps, timeout_s
        self.received = 0  # steps whose telemetry arrived
        self.answered: list[int] = []
        self.log: list[str] = []
        self.fail_in_begin: int | None = None
        self.fail_in_finish: type[Exception] | None = None
        self.housekept = threading.Event()

    @property
    def over(self) -> bool:
        return len(self.answered) == self.steps

    def fileno(self) -> int:
        return self.link.fileno()

    def pump(self) -> None:
        self.received += len(self.link.recv(64))

    def due(self) -> int | None:
        next_step = len(self.answered) + 1
        return next_step if self.received >= next_step else None

    def next_due_s(self) -> float | None:
        return None  # steps come with the link's data, as in lockstep

    def begin(self, t_ms: int) -> StepNeed | None:
        self.log.append(f"begin {t_ms}")
        if self.fail_in_begin == t_ms:
            raise RuntimeError(f"begin {t_ms} failed")
        return StepNeed(self.neighbours, t_ms * 1000, True, self.timeout_s)  # type: ignore[arg-type]

    def finish(self, t_ms: int) -> None:
        self.log.append(f"finish {t_ms}")
        if self.fail_in_finish is not None:
            raise self.fail_in_finish(f"step {t_ms}: nobody answered")
        self.answered.append(t_ms)

    def housekeep(self) -> None:
        self.housekept.set()

    def close(self) -> None:
        self.link.close()
        self.vehicle.close()


def _run_in_thread(
    driver: StepDriver, loop: ScriptedLoop
) -> tuple[threading.Thread, list[BaseException | None]]:
    ended: list[BaseException | None] = []

    def agent() -> None:
        try:
            driver.run(loop)
            ended.append(None)
        except Exception as error:
            ended.append(error)

    thread = threading.Thread(target=agent)
    thread.start()
    return thread, ended


def _fly_one_step(
    driver: StepDriver, loop: ScriptedLoop, neighbours: Neighbours
) -> list[BaseException | None]:
    """Run a one-step ``loop``: its telemetry, its neighbours' wake-up; how it ended."""
    thread, ended = _run_in_thread(driver, loop)
    loop.vehicle.send(b"k")
    neighbours.fire(1000)
    thread.join(WAIT_S)
    return ended


@pytest.fixture
def neighbours() -> Neighbours:
    return Neighbours()


def test_steps_begin_on_telemetry_and_finish_when_the_channel_wakes_them(neighbours: Neighbours) -> None:
    driver = StepDriver()
    loops = [ScriptedLoop(neighbours, 3), ScriptedLoop(neighbours, 3)]
    runs = [_run_in_thread(driver, loop) for loop in loops]
    for step in (1, 2, 3):
        for loop in loops:
            loop.vehicle.send(b"k")
        neighbours.fire(step * 1000, count=2)
    for thread, ended in runs:
        thread.join(WAIT_S)
        assert ended == [None]
    for loop in loops:
        assert loop.log == ["begin 1", "finish 1", "begin 2", "finish 2", "begin 3", "finish 3"]
        loop.close()


def test_a_step_is_not_finished_before_its_wake_up(neighbours: Neighbours) -> None:
    driver = StepDriver()
    loop = ScriptedLoop(neighbours, 1)
    thread, ended = _run_in_thread(driver, loop)
    loop.vehicle.send(b"k")
    with neighbours.lock:
        assert neighbours.registered.wait_for(lambda: bool(neighbours.wakes), WAIT_S)
    loop.housekept.clear()
    assert loop.housekept.wait(WAIT_S)  # the driver went round its housekeeping at least once
    assert loop.log == ["begin 1"]
    neighbours.fire(1000)
    thread.join(WAIT_S)
    assert ended == [None] and loop.log == ["begin 1", "finish 1"]
    loop.close()


def test_what_ends_a_loop_is_raised_to_its_agent_and_the_others_go_on(neighbours: Neighbours) -> None:
    driver = StepDriver()
    failing, flying = ScriptedLoop(neighbours, 2), ScriptedLoop(neighbours, 2)
    failing.fail_in_begin = 2
    runs = [_run_in_thread(driver, failing), _run_in_thread(driver, flying)]
    failing.vehicle.send(b"k")
    flying.vehicle.send(b"k")
    neighbours.fire(1000, count=2)
    failing.vehicle.send(b"k")
    flying.vehicle.send(b"k")
    neighbours.fire(2000)  # the failing loop ended in begin 2: only the other waits
    for thread, _ in runs:
        thread.join(WAIT_S)
    assert [str(e) for e in runs[0][1]] == ["begin 2 failed"]
    assert runs[1][1] == [None] and flying.answered == [1, 2]
    failing.close()
    flying.close()


def test_a_step_never_woken_is_finished_at_its_timeout_and_the_loop_reports_it(
    neighbours: Neighbours,
) -> None:
    driver = StepDriver()
    loop = ScriptedLoop(neighbours, 1, timeout_s=0.2)
    loop.fail_in_finish = TimeoutError
    thread, ended = _run_in_thread(driver, loop)
    loop.vehicle.send(b"k")
    thread.join(WAIT_S)
    assert [str(e) for e in ended] == ["step 1: nobody answered"]
    assert loop.log == ["begin 1", "finish 1"]
    loop.close()


def test_the_driver_serves_again_after_its_last_loop_ended(neighbours: Neighbours) -> None:
    driver = StepDriver()
    for _ in range(2):
        loop = ScriptedLoop(neighbours, 1)
        assert _fly_one_step(driver, loop, neighbours) == [None]
        loop.close()


def test_waits_poll_before_sleeping_only_while_they_are_short() -> None:
    driver = StepDriver()
    link, vehicle = socket.socketpair()
    selector = selectors.DefaultSelector()
    selector.register(link, selectors.EVENT_READ)
    try:
        assert driver._spinning
        assert driver._select(selector, 0.01) == []  # nothing came for 10 ms: a long wait
        assert not driver._spinning
        vehicle.send(b"k")
        assert len(driver._select(selector, 1.0)) == 1  # answered at once: short again
        assert driver._spinning
    finally:
        selector.close()
        link.close()
        vehicle.close()


def test_a_loop_whose_link_cannot_be_waited_on_ends_with_that_error_and_others_fly(
    neighbours: Neighbours,
) -> None:
    driver = StepDriver()
    broken, flying = ScriptedLoop(neighbours, 1), ScriptedLoop(neighbours, 1)
    broken.link.close()  # fileno() is now -1: the selector refuses it
    thread, ended = _run_in_thread(driver, broken)
    thread.join(WAIT_S)
    assert len(ended) == 1 and isinstance(ended[0], ValueError)
    assert _fly_one_step(driver, flying, neighbours) == [None]
    broken.close()
    flying.close()


class NewestFirstLoop(ScriptedLoop):
    """Its due step is the newest telemetry, as a lockstep agent's is (the simulator's stamp)."""

    def due(self) -> int | None:
        return self.received if self.received > len(self.answered) else None


def test_a_step_the_simulator_moved_on_from_is_finished_at_once_and_counted(neighbours: Neighbours) -> None:
    driver = StepDriver()
    loop = NewestFirstLoop(neighbours, 2)
    thread, ended = _run_in_thread(driver, loop)
    loop.vehicle.send(b"k")
    with neighbours.lock:
        assert neighbours.registered.wait_for(lambda: bool(neighbours.wakes), WAIT_S)
    loop.vehicle.send(b"k")  # step 2's telemetry while step 1 still waits: its grace ran out
    neighbours.fire(2000)
    thread.join(WAIT_S)
    assert ended == [None]
    assert loop.log == ["begin 1", "finish 1", "begin 2", "finish 2"]
    assert driver.late == {"overtaken": 1}
    loop.close()
