"""How a mission run hosts its agents: as threads of the supervisor's process, or as processes.

Both runners give the supervisor the same view: start them, wait, read each agent's outcome and
preflight failures, ask them to land (the shared stop event, or SIGINT to each process). An agent
process prints its outcome as one JSON line on stdout (``swarm-gcs agent``); its stderr goes to
``agent-<sysid>.log`` in the run directory.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Protocol

from gcs.agent import Agent, AgentOutcome, AgentSettings
from protocols.errors import UserError
from protocols.mission import Mission

_STOP_TIMEOUT_S = 60.0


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

    def pids(self) -> dict[int, int]:
        """Process id of each agent (processes only; empty for threads)."""

    def close(self) -> None:
        """Make sure every agent has ended (asks them to land, then stops them)."""


class ThreadAgents:
    """Every agent in a thread of this process, each with its own link and channel (one zenoh session)."""

    def __init__(
        self, mission_path: Path, mission: Mission, settings: dict[int, AgentSettings], stop: threading.Event
    ) -> None:
        del mission_path  # the agents share the parsed mission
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

    def failures(self) -> list[str]:
        with self._lock:
            return [self._failures[s] for s in sorted(self._failures)]

    def pids(self) -> dict[int, int]:
        return {}

    def close(self) -> None:
        self._stop.set()
        self.join(_STOP_TIMEOUT_S)


class ProcessAgents:
    """Every agent a ``swarm-gcs agent`` process (in its own session, so Ctrl-C reaches only us)."""

    def __init__(
        self, mission_path: Path, mission: Mission, settings: dict[int, AgentSettings], stop: threading.Event
    ) -> None:
        del mission
        self._mission_path = mission_path
        self._settings = settings
        self._stop = stop
        self._stop_sent = False
        self._processes: dict[int, subprocess.Popen] = {}
        self._outcomes: dict[int, AgentOutcome] = {}

    def _command(self, sysid: int, settings: AgentSettings) -> list[str]:
        command = [
            sys.executable, "-m", "gcs.cli", "agent", str(self._mission_path),
            "--vehicle", str(sysid), "--connection", settings.connection,
        ]  # fmt: skip
        if settings.run_dir is not None:
            command += ["--out", str(settings.run_dir)]
        for endpoint in settings.channel.connect:
            command += ["--zenoh-connect", endpoint]
        return command

    def start(self) -> None:
        for sysid, settings in self._settings.items():
            log_dir = settings.run_dir or Path.cwd()
            with (log_dir / f"agent-{sysid}.log").open("wb") as log:
                self._processes[sysid] = subprocess.Popen(
                    self._command(sysid, settings),
                    stdout=subprocess.PIPE,
                    stderr=log,
                    stdin=subprocess.DEVNULL,
                    start_new_session=True,
                )

    def _forward_stop(self) -> None:
        if self._stop.is_set() and not self._stop_sent:
            self._stop_sent = True
            for process in self._processes.values():
                if process.poll() is None:
                    process.send_signal(signal.SIGINT)

    def join(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.done() and time.monotonic() < deadline:
            self._forward_stop()
            time.sleep(min(0.02, max(deadline - time.monotonic(), 0.0)))  # polling child processes

    def done(self) -> bool:
        self._forward_stop()
        return all(process.poll() is not None for process in self._processes.values())

    def _outcome(self, sysid: int) -> AgentOutcome | None:
        process = self._processes[sysid]
        if process.poll() is None or process.stdout is None:
            return None
        for line in process.stdout.read().decode(errors="replace").splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue
            return AgentOutcome(**{**record, "lost": tuple(record["lost"])})
        return None

    def outcomes(self) -> dict[int, AgentOutcome]:
        for sysid in self._processes:
            if sysid not in self._outcomes:
                outcome = self._outcome(sysid)
                if outcome is not None:
                    self._outcomes[sysid] = outcome
        return dict(self._outcomes)

    def failures(self) -> list[str]:
        messages = []
        outcomes = self.outcomes()
        for sysid, process in sorted(self._processes.items()):
            if process.poll() is not None and sysid not in outcomes:
                log_dir = self._settings[sysid].run_dir or Path.cwd()
                lines = (log_dir / f"agent-{sysid}.log").read_text(errors="replace").strip().splitlines()
                last = lines[-1] if lines else f"exit status {process.returncode}"
                messages.append(last.removeprefix("swarm-gcs agent: error: "))
        return messages

    def pids(self) -> dict[int, int]:
        return {sysid: process.pid for sysid, process in self._processes.items()}

    def close(self) -> None:
        self._stop.set()
        self.join(_STOP_TIMEOUT_S)
        self.outcomes()  # read every outcome before the pipes close
        for process in self._processes.values():
            if process.poll() is None:
                process.kill()
                process.wait()
            if process.stdout is not None:
                process.stdout.close()
