"""How a mission run hosts its agents: as threads of the supervisor's process, or in processes.

Every runner gives the supervisor the same view: start them, wait, read each agent's outcome and
preflight failures, ask them to land (the shared stop event, or SIGINT to each process). The
modes (``--agents``):

- ``threads``: every agent a thread of the supervisor's process (one zenoh session, one core: the
  GIL serialises them);
- ``processes``: one ``swarm-gcs agent`` process per vehicle (one zenoh session each);
- ``groups[:K]``: K ``swarm-gcs agent`` processes (default: the CPU count, at most the vehicle
  count), each running a contiguous block of the vehicles (by system id) as threads on one zenoh
  session, so that the agents use every core without one session per vehicle.

An agent process prints one JSON line on stdout per vehicle as soon as that vehicle's agent ends:
its outcome (the fields of :class:`gcs.agents.agent.AgentOutcome`), or ``{"sysid": S, "error": "..."}``
when it failed without one (preflight). Its stderr goes to ``agent-<first sysid>.log`` in the run
directory. A process that dies leaves its remaining vehicles without an outcome: the supervisor
reports each of them lost.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Protocol

from gcs.agents.agent import Agent, AgentOutcome, AgentSettings
from protocols.errors import UserError
from protocols.mission import Mission

_STOP_TIMEOUT_S = 60.0
_ERROR_PREFIX = "swarm-gcs agent: error: "


class AgentRunner(Protocol):
    """What the supervisor needs of a set of running agents."""

    def start(self) -> None:
        """Start every agent."""

    def join(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for the agents to end (returns earlier when they all have)."""

    def done(self) -> bool:
        """True when every agent has ended."""

    def outcomes(self) -> dict[int, AgentOutcome]:
        """The outcome of every agent that reported one, by system id."""

    def failures(self) -> list[str]:
        """Preflight or crash messages of agents that ended without an outcome."""

    def failure_of(self, sysid: int) -> str | None:
        """Why the agent of ``sysid`` ended without an outcome (its error, or its process's last
        words), or None when it has not (yet)."""

    def pids(self) -> dict[int, int]:
        """Process id hosting each agent, by system id (processes and groups only; empty for threads)."""

    def close(self) -> None:
        """Make sure every agent has ended (asks them to land, then stops them)."""


@dataclass(frozen=True)
class AgentsMode:
    """A parsed ``--agents`` value.

    Attributes:
        kind: ``threads``, ``processes`` or ``groups``.
        groups: the number of agent processes asked for (``groups`` only; None: the CPU count).
    """

    kind: str
    groups: int | None = None

    @classmethod
    def parse(cls, text: str) -> AgentsMode:
        """Parse ``threads``, ``processes``, ``groups`` or ``groups:K`` (K ≥ 1).

        Raises:
            UserError: any other value (one line naming it and the accepted forms).
        """
        kind, colon, count = text.partition(":")
        if kind in ("threads", "processes", "groups") and not colon:
            return cls(kind)
        if kind == "groups" and count.isdigit() and int(count) >= 1:
            return cls(kind, int(count))
        raise UserError(
            f"--agents must be 'threads', 'processes', 'groups' or 'groups:K' with K >= 1, not {text!r}."
        )

    def vehicle_groups(self, sysids: Sequence[int]) -> list[tuple[int, ...]]:
        """The system ids each agent process runs (empty for ``threads``).

        ``groups`` splits the vehicles, sorted by system id, into K contiguous blocks whose sizes
        differ by at most one; K is capped at the vehicle count.
        """
        ordered = sorted(sysids)
        if self.kind == "threads":
            return []
        if self.kind == "processes":
            return [(sysid,) for sysid in ordered]
        count = min(self.groups or os.cpu_count() or 1, len(ordered))
        size, extra = divmod(len(ordered), count)
        bounds = [i * size + min(i, extra) for i in range(count + 1)]
        return [tuple(ordered[bounds[i] : bounds[i + 1]]) for i in range(count)]

    def runner(
        self, mission_path: Path, mission: Mission, settings: dict[int, AgentSettings], stop: threading.Event
    ) -> AgentRunner:
        """The runner of this mode for the agents of ``settings``."""
        if self.kind == "threads":
            return ThreadAgents(mission, settings, stop)
        return ProcessAgents(mission_path, settings, stop, self.vehicle_groups(list(settings)))


class ThreadAgents:
    """Every agent in a thread of this process, each with its own link and channel (one zenoh session)."""

    def __init__(self, mission: Mission, settings: dict[int, AgentSettings], stop: threading.Event) -> None:
        self._agents = {sysid: Agent(mission, sysid, s, stop=stop) for sysid, s in settings.items()}
        self._stop = stop
        self._outcomes: dict[int, AgentOutcome] = {}
        self._failures: dict[int, str] = {}
        self._lock = threading.Lock()
        self._threads = [
            threading.Thread(target=self._run, args=(sysid,), name=f"agent-{sysid}", daemon=True)
            for sysid in self._agents
        ]

    def _run(self, sysid: int) -> None:
        try:
            outcome = self._agents[sysid].run()
        except UserError as error:
            with self._lock:
                self._failures[sysid] = str(error)
            return
        except Exception as error:  # an agent's bug must not hang the run: report it as a failure
            with self._lock:
                self._failures[sysid] = f"vehicle {sysid}: agent crashed: {error!r}"
            return
        with self._lock:
            self._outcomes[sysid] = outcome

    def start(self) -> None:
        for thread in self._threads:
            thread.start()

    def join(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        for thread in self._threads:
            thread.join(max(deadline - time.monotonic(), 0.0))

    def done(self) -> bool:
        return not any(thread.is_alive() for thread in self._threads)

    def outcomes(self) -> dict[int, AgentOutcome]:
        with self._lock:
            return dict(self._outcomes)

    def failed(self) -> dict[int, str]:
        """The failure message of every agent that ended without an outcome, by system id."""
        with self._lock:
            return dict(self._failures)

    def failures(self) -> list[str]:
        failed = self.failed()
        return [failed[s] for s in sorted(failed)]

    def failure_of(self, sysid: int) -> str | None:
        return self.failed().get(sysid)

    def pids(self) -> dict[int, int]:
        return {}

    def close(self) -> None:
        self._stop.set()
        self.join(_STOP_TIMEOUT_S)


class _AgentProcess:
    """One ``swarm-gcs agent`` process and the outcome lines it has printed so far."""

    def __init__(self, command: list[str], sysids: tuple[int, ...], log_path: Path) -> None:
        self.sysids = sysids
        self.log_path = log_path
        with log_path.open("wb") as log:
            self.popen = subprocess.Popen(
                command,
                stdout=subprocess.PIPE,
                stderr=log,
                stdin=subprocess.DEVNULL,
                start_new_session=True,  # Ctrl-C reaches the supervisor only, which forwards it
            )
        self.outcomes: dict[int, AgentOutcome] = {}
        self.errors: dict[int, str] = {}
        self.lock = threading.Lock()
        assert self.popen.stdout is not None
        self._reader = threading.Thread(
            target=self._read, args=(self.popen.stdout,), name=f"agent-{sysids[0]}-stdout", daemon=True
        )
        self._reader.start()

    def _read(self, stdout: IO[bytes]) -> None:
        """Collect each vehicle's line as it comes (the supervisor learns of failures at once)."""
        for raw in stdout:
            try:
                record = json.loads(raw)
            except json.JSONDecodeError:
                continue
            if not isinstance(record, dict) or record.get("sysid") not in self.sysids:
                continue
            with self.lock:
                if "error" in record:
                    self.errors[record["sysid"]] = str(record["error"])
                else:
                    self.outcomes[record["sysid"]] = AgentOutcome(**{**record, "lost": tuple(record["lost"])})

    def ended(self) -> bool:
        """True when the process has exited and everything it printed has been read."""
        if self.popen.poll() is None:
            return False
        self._reader.join()
        return True

    def failures(self) -> list[str]:
        """Its vehicles' errors, and for a process that ended silent on some vehicles, why."""
        with self.lock:
            messages = [self.errors[s] for s in sorted(self.errors)]
            silent = [s for s in self.sysids if s not in self.outcomes and s not in self.errors]
        if silent and self.ended():
            last = self._last_words()
            messages.append(last if len(self.sysids) == 1 else f"vehicles {silent}: {last}")
        return messages

    def failure_of(self, sysid: int) -> str | None:
        """The vehicle's error line, else (once the process has ended) its last stderr line."""
        with self.lock:
            if sysid in self.errors:
                return self.errors[sysid]
            if sysid in self.outcomes:
                return None
        return f"vehicle {sysid}: its agent process ended: {self._last_words()}" if self.ended() else None

    def _last_words(self) -> str:
        lines = self.log_path.read_text(errors="replace").strip().splitlines()
        return lines[-1].removeprefix(_ERROR_PREFIX) if lines else f"exit status {self.popen.returncode}"

    def close(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait()
        self._reader.join()
        assert self.popen.stdout is not None
        self.popen.stdout.close()


class ProcessAgents:
    """The agents in ``swarm-gcs agent`` processes: one per vehicle, or one per group of vehicles.

    Args:
        mission_path: the mission file each process loads.
        settings: each vehicle's settings (its connection, the channel to join, the run directory).
        stop: set to make every agent land and stop (forwarded to the processes as SIGINT).
        groups: the system ids of each process (default: one process per vehicle).
    """

    def __init__(
        self,
        mission_path: Path,
        settings: dict[int, AgentSettings],
        stop: threading.Event,
        groups: Sequence[tuple[int, ...]] | None = None,
    ) -> None:
        self._mission_path = mission_path
        self._settings = settings
        self._groups = list(groups) if groups is not None else [(sysid,) for sysid in settings]
        self._stop = stop
        self._stop_sent = False
        self._processes: list[_AgentProcess] = []

    def _command(self, sysids: tuple[int, ...]) -> list[str]:
        first = self._settings[sysids[0]]  # the run directory and channel are the same for all
        command = [sys.executable, "-m", "gcs.cli", "agent", str(self._mission_path)]
        for sysid in sysids:
            command += ["--vehicle", str(sysid), "--connection", self._settings[sysid].connection]
        command += ["--preflight-timeout", f"{first.preflight_timeout_s:g}"]
        if first.run_dir is not None:
            command += ["--out", str(first.run_dir)]
        for endpoint in first.channel.connect:
            command += ["--zenoh-connect", endpoint]
        return command

    def start(self) -> None:
        for sysids in self._groups:
            log_dir = self._settings[sysids[0]].run_dir or Path.cwd()
            self._processes.append(
                _AgentProcess(self._command(sysids), sysids, log_dir / f"agent-{sysids[0]}.log")
            )

    def _forward_stop(self) -> None:
        if self._stop.is_set() and not self._stop_sent:
            self._stop_sent = True
            for process in self._processes:
                if process.popen.poll() is None:
                    process.popen.send_signal(signal.SIGINT)

    def join(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.done() and time.monotonic() < deadline:
            self._forward_stop()
            time.sleep(min(0.02, max(deadline - time.monotonic(), 0.0)))  # polling child processes

    def done(self) -> bool:
        self._forward_stop()
        return all(process.ended() for process in self._processes)

    def outcomes(self) -> dict[int, AgentOutcome]:
        outcomes: dict[int, AgentOutcome] = {}
        for process in self._processes:
            with process.lock:
                outcomes.update(process.outcomes)
        return outcomes

    def failures(self) -> list[str]:
        return [message for process in self._processes for message in process.failures()]

    def failure_of(self, sysid: int) -> str | None:
        for process in self._processes:
            if sysid in process.sysids:
                return process.failure_of(sysid)
        return None

    def pids(self) -> dict[int, int]:
        return {sysid: process.popen.pid for process in self._processes for sysid in process.sysids}

    def close(self) -> None:
        self._stop.set()
        self.join(_STOP_TIMEOUT_S)
        for process in self._processes:
            process.close()
