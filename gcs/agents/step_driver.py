"""One thread that runs the control steps of every agent in this process.

Why not a thread per agent doing its own waiting: each control step waits twice, for the
vehicle's telemetry and for the neighbours' states, and with a thread per agent every wait ended
in a hand-over of the GIL. With 64 agents in one process those hand-overs were most of the cost
of a step: a 64-vehicle grid spent a third of its CPU in the kernel (about 110 futex calls per
vehicle per step, measured with ``strace -c``) and ran at 0.5-0.6x real time. The driver waits on
everything at once instead: one selector over every vehicle link, and the channels'
:meth:`~gcs.agents.neighbours.NeighbourChannel.notify_when_step` wake-ups, which in-process arrive on
the driver's own thread (a state published by one agent is delivered inside its ``put``).

The agent keeps its step logic (:class:`StepLoop`); the driver only decides when to call it. An
agent thread hands its loop over with :meth:`StepDriver.run`, which blocks until the loop is over
and raises, on the agent's thread, whatever ended it. A call of the loop that blocks (a command
waiting for its acknowledgement, an epoch announcement not yet received) holds up the other
agents of the process for that long; it does not deadlock them, as what it waits for comes from
outside the process's steps. A lockstep flight step whose vehicle has already sent the next step's
telemetry is finished at once: the simulator moved on without its answer (its grace period ran
out while a neighbour's state was missing), and the loop judges who is missing
(:mod:`gcs.agents.loss_watch`). A wait for the links polls briefly before it sleeps while waits are
short (:meth:`StepDriver._select`): in lockstep the simulator's answer comes sooner than a sleeping
thread wakes.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import os
import selectors
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from gcs.agents.neighbours import NeighbourChannel

# How often every loop's housekeeping runs (stop requests, link loss, heartbeats, step deadlines).
_HOUSEKEEPING_PERIOD_S = 0.05
# A wait for the links first polls for this long before it sleeps, as long as waits have been
# shorter than _SHORT_WAIT_S (see StepDriver._select).
_SPIN_S = 0.0005
_SHORT_WAIT_S = 0.002


@dataclass(frozen=True)
class StepNeed:
    """What a begun step waits for before it can be finished.

    Attributes:
        channel: the agent's neighbour channel.
        t_us: the step.
        exact: the neighbours' states of exactly ``t_us`` (else of ``t_us`` or later).
        timeout_s: how long to wait before finishing anyway (the loop then reports who is missing).
    """

    channel: NeighbourChannel
    t_us: int
    exact: bool
    timeout_s: float


class StepLoop(Protocol):
    """An agent's steps, as the driver calls them (every call on the driver's thread).

    Any call may raise to end the loop; the exception reaches the agent's thread.
    """

    @property
    def over(self) -> bool:
        """True once the loop has nothing more to do (checked after every call)."""

    def fileno(self) -> int:
        """The vehicle link's file descriptor, waited on for telemetry."""

    def pump(self) -> None:
        """Read and dispatch what the vehicle has sent, without waiting."""

    def due(self) -> int | None:
        """The step (swarm clock, ms) to begin now, or None."""

    def next_due_s(self) -> float | None:
        """When (``time.monotonic`` seconds) a step falls due with no input from outside: the next
        tick of a real-time loop. None for a loop whose steps come with its telemetry (lockstep)."""

    def begin(self, t_ms: int) -> StepNeed | None:
        """Begin step ``t_ms`` (publish the state); what it waits for, or None to finish at once."""

    def finish(self, t_ms: int) -> None:
        """Finish step ``t_ms`` (read the neighbours' states without waiting, answer the vehicle)."""

    def housekeep(self) -> None:
        """Periodic checks and chores: a stop request, the link's silence, heartbeats."""


class _Run:
    """One loop in the driver's care: what it waits for and how it ended."""

    def __init__(self, loop: StepLoop) -> None:
        self.loop = loop
        self.t_ms = -1  # the step begun and not yet finished
        self.waiting: object | None = None  # the token of the wake-up awaited, None when idle
        self.exact = False  # the wait is for states of exactly that step (a lockstep flight step)
        self.deadline_s = 0.0
        self.done = threading.Event()
        self.error: BaseException | None = None


class StepDriver:
    """Runs the step loops handed to it on one thread of its own (see the module docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._incoming: list[_Run] = []
        self._thread: threading.Thread | None = None
        self._thread_id = -1
        self._woken: collections.deque[tuple[_Run, object]] = collections.deque()
        self._wake_read, self._wake_write = os.pipe()
        os.set_blocking(self._wake_read, False)
        os.set_blocking(self._wake_write, False)
        # A byte is in the pipe and not yet drained (a plain flag: its reads and writes are atomic).
        self._poked = False
        self._spinning = True  # the last waits were short: poll before sleeping (see _select)
        # Steps finished before their neighbours' states were in: "overtaken" (the simulator moved on
        # without the step's answer) and "timeout" (the wait's wall-clock timeout ran out).
        self.late: collections.Counter[str] = collections.Counter()

    def run(self, loop: StepLoop) -> None:
        """Run ``loop`` until it is over; raises what ended it otherwise (on the calling thread)."""
        run = _Run(loop)
        with self._lock:
            self._incoming.append(run)
            if self._thread is None:
                self._thread = threading.Thread(target=self._serve, name="step-driver", daemon=True)
                self._thread.start()
        self._poke()
        run.done.wait()
        if run.error is not None:
            raise run.error

    # --- wake-ups ---------------------------------------------------------------------------

    def _poke(self) -> None:
        """Wake the driver's select (from any thread; one byte however often it is called)."""
        if not self._poked:
            self._poked = True
            with contextlib.suppress(BlockingIOError):
                os.write(self._wake_write, b"\0")

    def _wake(self, run: _Run, token: object) -> None:
        """A channel's notification that ``run``'s step can be finished (any thread)."""
        self._woken.append((run, token))
        if threading.get_ident() != self._thread_id:
            self._poke()

    # --- the driver's thread ------------------------------------------------------------------

    def _serve(self) -> None:
        self._thread_id = threading.get_ident()
        selector = selectors.DefaultSelector()
        selector.register(self._wake_read, selectors.EVENT_READ, None)
        active: set[_Run] = set()
        timed: set[_Run] = set()  # loops on a clock of their own (real time): woken at their ticks
        next_housekeeping_s = 0.0
        try:
            while True:
                with self._lock:
                    incoming, self._incoming = self._incoming, []
                    if not incoming and not active:
                        self._thread = None
                        return
                for run in incoming:
                    active.add(run)
                    if run.loop.next_due_s() is not None:
                        timed.add(run)
                    self._call(run, active, selector, functools.partial(self._started, selector))
                timed &= active
                timeout_s = 0.0 if self._woken else self._timeout(timed)
                for key, _ in self._select(selector, timeout_s):
                    if key.data is None:  # drained before the flag is cleared: no wake-up is lost
                        with contextlib.suppress(BlockingIOError):
                            os.read(self._wake_read, 4096)
                        self._poked = False
                    elif key.data in active:
                        self._call(key.data, active, selector, self._pumped)
                while self._woken:
                    run, token = self._woken.popleft()
                    if run in active and run.waiting is token:
                        self._call(run, active, selector, self._finished)
                now_s = time.monotonic()
                for run in list(timed):
                    due_s = run.loop.next_due_s()
                    if run.waiting is None and due_s is not None and now_s >= due_s:
                        self._call(run, active, selector, self._pumped)
                if now_s >= next_housekeeping_s:
                    next_housekeeping_s = now_s + _HOUSEKEEPING_PERIOD_S
                    for run in list(active):
                        self._call(run, active, selector, self._housekept)
        except BaseException as error:  # a fault of the driver itself: no agent may wait forever
            with self._lock:
                stranded, self._incoming = active | set(self._incoming), []
                self._thread = None
            for run in stranded:
                run.error = RuntimeError(f"the step driver failed: {error!r}")
                run.done.set()
            raise
        finally:
            selector.close()

    @staticmethod
    def _timeout(timed: set[_Run]) -> float:
        """How long to wait for the links: the housekeeping period, or less when a tick is due sooner."""
        timeout_s = _HOUSEKEEPING_PERIOD_S
        if timed:
            now_s = time.monotonic()
            for run in timed:
                due_s = run.loop.next_due_s()
                if due_s is not None:
                    timeout_s = min(timeout_s, max(due_s - now_s, 0.0))
        return timeout_s

    def _select(
        self, selector: selectors.BaseSelector, timeout_s: float
    ) -> list[tuple[selectors.SelectorKey, int]]:
        """``selector.select(timeout_s)``, polling for up to :data:`_SPIN_S` first while waits are short.

        In lockstep the simulator answers a step in a few hundred microseconds, and a thread put to
        sleep for that long costs about as much again to wake (S1: 17.0-20.1x real time sleeping at
        once, 20.5-22.0x polling first, six alternated runs each; grids of 16 and 64 unchanged).
        A wait that took longer than :data:`_SHORT_WAIT_S` (telemetry paced in real time) turns
        the polling off until waits are short again, so a real-time run polls for at most one
        :data:`_SPIN_S` per control period.
        """
        start_s = time.perf_counter()
        if timeout_s > 0.0 and self._spinning:
            end_s = start_s + _SPIN_S
            while not (events := selector.select(0.0)) and time.perf_counter() < end_s:
                pass
            if events:
                return events
        events = selector.select(timeout_s)
        if timeout_s > 0.0:
            self._spinning = time.perf_counter() - start_s < _SHORT_WAIT_S
        return events

    def _call(
        self, run: _Run, active: set[_Run], selector: selectors.BaseSelector, step: Callable[[_Run], None]
    ) -> None:
        """Call ``step(run)``; end the run when it raises or its loop is over."""
        try:
            step(run)
            if not run.loop.over:
                return
        except BaseException as error:  # delivered to the agent's thread, never lost
            run.error = error
        active.discard(run)
        with contextlib.suppress(KeyError, ValueError):  # it ended before it was registered
            selector.unregister(run.loop.fileno())
        run.done.set()

    def _started(self, selector: selectors.BaseSelector, run: _Run) -> None:
        selector.register(run.loop.fileno(), selectors.EVENT_READ, run)
        self._advance(run)

    def _pumped(self, run: _Run) -> None:
        run.loop.pump()
        if run.waiting is not None and run.exact and (due := run.loop.due()) is not None and due > run.t_ms:
            # The simulator moved on without this step's answer (its grace period ran out while a
            # neighbour's state was missing): finish it now; the loop judges the missing ones.
            self.late["overtaken"] += 1
            self._finished(run)
            return
        self._advance(run)

    def _advance(self, run: _Run) -> None:
        """Begin every step that is due (one at a time), finishing those that need nothing."""
        while run.waiting is None and not run.loop.over:
            t_ms = run.loop.due()
            if t_ms is None:
                return
            need = run.loop.begin(t_ms)
            if run.loop.over:
                return
            if need is None:
                run.loop.finish(t_ms)
                continue
            token = object()
            run.t_ms, run.waiting, run.exact = t_ms, token, need.exact
            run.deadline_s = time.monotonic() + need.timeout_s
            need.channel.notify_when_step(
                need.t_us, functools.partial(self._wake, run, token), exact=need.exact
            )

    def _finished(self, run: _Run) -> None:
        run.waiting = None
        run.loop.finish(run.t_ms)
        self._advance(run)

    def _housekept(self, run: _Run) -> None:
        run.loop.housekeep()
        if run.waiting is not None and time.monotonic() >= run.deadline_s:
            self.late["timeout"] += 1
            self._finished(run)  # the loop judges the neighbours still missing


_DRIVER = StepDriver()


def step_driver() -> StepDriver:
    """This process's driver, shared by all its agents."""
    return _DRIVER
