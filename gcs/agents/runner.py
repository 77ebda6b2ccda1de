"""How a mission run hosts its agents: as threads of the supervisor's process, in processes, or
not at all (agents started elsewhere).

Every runner gives the supervisor the same view: start them, wait, read each agent's outcome and
preflight failures, ask them to land (the shared stop event, or SIGINT to each process). The
modes (``--agents``):

- ``threads``: every agent a thread of the supervisor's process (one zenoh session, one core: the
  GIL serialises them);
- ``processes``: one ``swarm-gcs agent`` process per vehicle (one zenoh session each);
- ``groups[:K]``: K ``swarm-gcs agent`` processes (default: the CPU count, at most the vehicle
  count), each running a contiguous block of the vehicles (by system id) as threads on one zenoh
  session, so that the agents use every core without one session per vehicle;
- ``external``: none; the agents are ``swarm-gcs agent`` processes someone else started (other
  machines, other containers), connected to the supervisor's zenoh endpoint. See
  :class:`ExternalAgents`.

An agent process prints one JSON line on stdout per vehicle as soon as that vehicle's agent ends:
its outcome (the fields of :class:`gcs.agents.agent.AgentOutcome`), or ``{"sysid": S, "error": "..."}``
when it failed without one (preflight). Its stderr goes to ``agent-<first sysid>.log`` in the run
directory. A process that dies leaves its remaining vehicles without an outcome: the supervisor
reports each of them lost.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Protocol

from gcs.agents.agent import Agent, AgentOutcome, AgentSettings
from gcs.agents.neighbours import ReportChannel
from gcs.results.logs import tlog_path
from protocols.codec import AgentReport
from protocols.errors import UserError
from protocols.mission import Mission
from protocols.mission_models import SITL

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
        kind: ``threads``, ``processes``, ``groups`` or ``external``.
        groups: the number of agent processes asked for (``groups`` only; None: the CPU count).
    """

    kind: str
    groups: int | None = None

    @classmethod
    def parse(cls, text: str) -> AgentsMode:
        """Parse ``threads``, ``processes``, ``groups``, ``groups:K`` (K ≥ 1) or ``external``.

        Raises:
            UserError: any other value (one line naming it and the accepted forms).
        """
        kind, colon, count = text.partition(":")
        if kind in ("threads", "processes", "groups", "external") and not colon:
            return cls(kind)
        if kind == "groups" and count.isdigit() and int(count) >= 1:
            return cls(kind, int(count))
        raise UserError(
            "--agents must be 'threads', 'processes', 'groups', 'groups:K' with K >= 1 or 'external', "
            f"not {text!r}."
        )

    def vehicle_groups(self, sysids: Sequence[int]) -> list[tuple[int, ...]]:
        """The system ids each agent process runs (empty for ``threads`` and ``external``).

        ``groups`` splits the vehicles, sorted by system id, into K contiguous blocks whose sizes
        differ by at most one; K is capped at the vehicle count.
        """
        ordered = sorted(sysids)
        if self.kind in ("threads", "external"):
            return []
        if self.kind == "processes":
            return [(sysid,) for sysid in ordered]
        count = min(self.groups or os.cpu_count() or 1, len(ordered))
        size, extra = divmod(len(ordered), count)
        bounds = [i * size + min(i, extra) for i in range(count + 1)]
        return [tuple(ordered[bounds[i] : bounds[i + 1]]) for i in range(count)]

    def check(self, mission: Mission) -> None:
        """Refuse a mission this mode cannot fly, before anything starts.

        External agents must reach the vehicles themselves (so none may be the supervisor's own
        built-in SITL, whose ports are ephemeral) and the supervisor (so the mission names the
        zenoh endpoint it listens on, or the router both use).

        Raises:
            UserError: one line naming the vehicle or the field.
        """
        if self.kind != "external":
            return
        builtin = [v.system_id for v in mission.vehicles if v.connection == SITL]
        if builtin:
            raise UserError(
                f"--agents external: vehicles {builtin} have connection 'sitl', the supervisor's own "
                "simulator, which agents elsewhere cannot reach: give their endpoints (e.g. a "
                "'swarm-gcs sitl' beside the agents)."
            )
        if not mission.zenoh.listen and not mission.zenoh.connect:
            raise UserError(
                "--agents external: the mission's zenoh section names no listen (or connect) endpoint, "
                "so the agents elsewhere have nothing to connect to: give zenoh.listen."
            )

    def runner(
        self, mission_path: Path, mission: Mission, settings: dict[int, AgentSettings], stop: threading.Event
    ) -> AgentRunner:
        """The runner of this mode for the agents of ``settings``."""
        if self.kind == "threads":
            return ThreadAgents(mission, settings, stop)
        if self.kind == "external":
            return ExternalAgents(mission, settings, stop)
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
            # and keep where it came from (an agent log's one line 'RuntimeError('Already borrowed')'
            # from a multi-host flight under load told nobody which call raised it).
            traceback.print_exc(file=sys.stderr)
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


_REPORT_GRACE_S = 5.0  # how long after its token left an agent's report may still arrive
_LAND_REPEAT_S = 1.0  # a land request is repeated until every agent has reported


class ExternalAgents:
    """Agents someone else started (``--agents external``): the supervisor only waits for them.

    Nothing is started. The agents are ``swarm-gcs agent MISSION --vehicle N ... --zenoh-connect
    <the supervisor's endpoint> --out DIR`` processes on other hosts or containers. The runner
    follows them over zenoh (:class:`gcs.agents.neighbours.ReportChannel`, on the supervisor's own
    session):

    - presence: every vehicle's liveliness token must appear within the preflight timeout, else the
      run fails naming the vehicles that never appeared (the supervisor's preflight then gives the
      agents the same timeout to publish their first state);
    - outcomes: each agent publishes its report when it ends; a vehicle whose token left without
      a report (a process killed, a host lost) is a failure after :data:`_REPORT_GRACE_S`;
    - landing: when the run must stop (Ctrl-C, the time limit, an abort) the land request is
      published, and repeated, until every agent has reported;
    - tlogs: the report says where the agent wrote its vehicle's tlog (its ``--out``). When that is
      not the run directory but a path the supervisor sees too (a volume shared with the agents'
      containers, mounted at the same path), the tlog is moved into the run directory; when it is
      unreadable here, or the agent kept none, the vehicle's outcome becomes a failure saying so
      (the run is judged from tlogs only).
    """

    def __init__(self, mission: Mission, settings: dict[int, AgentSettings], stop: threading.Event) -> None:
        self._settings = settings
        self._stop = stop
        first = next(iter(settings.values()))
        self._config = first.channel
        self._preflight_timeout_s = first.preflight_timeout_s
        self._swarm = mission.swarm
        self._channel: ReportChannel | None = None
        self._deadline = math.inf
        self._gone_since: dict[int, float] = {}
        self._outcomes: dict[int, AgentOutcome] = {}
        self._failures: dict[int, str] = {}
        self._next_land = 0.0
        self._lock = threading.Lock()  # the service's live feed reads the outcomes from its thread

    def start(self) -> None:
        self._channel = ReportChannel(self._swarm, self._config, supervise=True)
        self._deadline = time.monotonic() + self._preflight_timeout_s

    def _update(self) -> None:
        """Take in new reports, notice silent departures and forward a stop."""
        with self._lock:
            self._update_locked()

    def _update_locked(self) -> None:
        assert self._channel is not None
        now = time.monotonic()
        for sysid, report in self._channel.reports().items():
            if sysid in self._settings and sysid not in self._outcomes and sysid not in self._failures:
                self._take(report)
        alive, appeared = self._channel.alive(), self._channel.appeared()
        for sysid in self._settings:
            if sysid in self._outcomes or sysid in self._failures:
                continue
            if sysid in appeared and sysid not in alive:
                since = self._gone_since.setdefault(sysid, now)
                if now - since > _REPORT_GRACE_S:
                    self._failures[sysid] = (
                        f"vehicle {sysid}: its agent left the zenoh channel without reporting how it "
                        "ended (its process died, or its host was lost)"
                    )
            else:
                self._gone_since.pop(sysid, None)
        missing = sorted(set(self._settings) - appeared - set(self._failures) - set(self._outcomes))
        if missing and (now > self._deadline or self._stop.is_set()):
            endpoints = ", ".join(self._config.connect) or "the mission's zenoh endpoint"
            message = (
                f"vehicles {missing} never appeared on the zenoh channel within "
                f"{self._preflight_timeout_s:g} s (--agents external: start 'swarm-gcs agent MISSION "
                f"--vehicle N --zenoh-connect ENDPOINT --out DIR' for each, connected to {endpoints})"
            )
            for sysid in missing:
                self._failures[sysid] = message
        if self._stop.is_set() and not self._settled() and now >= self._next_land:
            self._next_land = now + _LAND_REPEAT_S
            self._channel.request_land("the supervisor stopped the run")

    def _take(self, report: AgentReport) -> None:
        """Record one report, with its vehicle's tlog brought into the run directory."""
        sysid = report.sysid
        if not report.status:
            self._failures[sysid] = report.error
            return
        outcome = AgentOutcome(
            sysid, report.status, report.reason, report.lost, report.landed, report.hold_t_us, report.detected
        )
        problem = self._bring_tlog(sysid, report.tlog)
        if problem is not None:
            outcome = AgentOutcome(sysid, "failed", problem, report.lost, report.landed)
        self._outcomes[sysid] = outcome

    def _bring_tlog(self, sysid: int, written: str) -> str | None:
        """Move the agent's tlog into the run directory; None when it is there, else why not."""
        run_dir = self._settings[sysid].run_dir
        if run_dir is None:
            return None
        if not written:
            return f"vehicle {sysid}: its agent kept no tlog (start it with --out DIR)"
        here, source = tlog_path(run_dir, sysid), Path(written)
        if here.exists() and (not source.exists() or source.samefile(here)):
            return None  # written into the run directory (seen here under another path, or the same)
        try:
            shutil.move(source, here)
        except OSError as error:
            return (
                f"vehicle {sysid}: its agent's tlog {written} cannot be brought into {run_dir} "
                f"({error.strerror or error}): give the agents an --out the supervisor sees at the same path "
                "(a shared volume)"
            )
        return None

    def _settled(self) -> bool:
        """Every vehicle has reported or failed (the lock held)."""
        return len(self._outcomes) + len(self._failures) >= len(self._settings)

    def join(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.done() and time.monotonic() < deadline:
            time.sleep(min(0.02, max(deadline - time.monotonic(), 0.0)))  # reports arrive on zenoh's threads

    def done(self) -> bool:
        if self._channel is None:
            return True
        self._update()
        with self._lock:
            return self._settled()

    def outcomes(self) -> dict[int, AgentOutcome]:
        with self._lock:
            return dict(self._outcomes)

    def failures(self) -> list[str]:
        if self._channel is not None:
            self._update()
        with self._lock:
            return list(dict.fromkeys(self._failures[s] for s in sorted(self._failures)))

    def failure_of(self, sysid: int) -> str | None:
        with self._lock:
            return self._failures.get(sysid)

    def pids(self) -> dict[int, int]:
        return {}

    def close(self) -> None:
        if self._channel is None:
            return
        self._stop.set()
        self.join(_STOP_TIMEOUT_S)
        self._channel.close()
        self._channel = None
