"""The service's runs: one flying at a time, on the same :class:`gcs.run.supervisor.Supervisor` that
``swarm-gcs run`` uses (one code path), on a thread of the service; and every past run found in
its runs folder (any run directory, whoever flew it).

A run the service flew also leaves ``service.json`` in its directory (status, reasons, when), so a
service started later still lists it with its verdict.
"""

from __future__ import annotations

import contextlib
import json
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from gcs.run.forwarding import Forwarder
from gcs.run.supervisor import RunResult, Supervisor
from gcs.service.link_watch import LinkWatch
from gcs.service.live import LiveFeed
from gcs.service.missions import StagedMission
from gcs.service.scene import mission_scene
from protocols.errors import UserError

SERVICE_FILENAME = "service.json"
_RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,150}$")


class RunBusyError(Exception):
    """A run is flying: the service flies one at a time."""


@dataclass(frozen=True)
class RunOptions:
    """How to fly a run (the ``swarm-gcs run`` options the service offers).

    Attributes:
        agents: ``threads``, ``processes``, ``groups[:K]`` or ``external``
            (:class:`gcs.agents.runner.AgentsMode`).
        mavlink_out: pymavlink outputs to forward the telemetry to (:mod:`gcs.run.forwarding`).
        mavlink_commands: pass what the forwarded tools send a vehicle on to it.
    """

    agents: str = "threads"
    mavlink_out: tuple[str, ...] = ()
    mavlink_commands: bool = False


@dataclass
class ActiveRun:
    """A run the service started."""

    run_id: str
    supervisor: Supervisor
    feed: LiveFeed
    forwarder: Forwarder
    started_s: float = field(default_factory=time.time)
    status: str = "flying"
    reasons: list[str] = field(default_factory=list)
    result: RunResult | None = None
    thread: threading.Thread | None = None

    @property
    def flying(self) -> bool:
        """Not yet over (an abort lands the swarm first, then it is over)."""
        return self.status in ("flying", "aborting")


def run_summary(run_dir: Path) -> dict:
    """What the runs list says of a run directory (from its files alone)."""
    service = _read_json(run_dir / SERVICE_FILENAME) or {}
    metrics = run_dir / "metrics.json"
    status = service.get("status") or ("finished" if metrics.exists() else "incomplete")
    return {
        "id": run_dir.name,
        "status": status,
        "ok": service.get("ok"),
        "reasons": service.get("reasons", []),
        "started_s": service.get("started_s", run_dir.stat().st_mtime),
        "mission": service.get("mission"),
        "has_metrics": metrics.exists(),
    }


def _read_json(path: Path) -> dict | None:
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return document if isinstance(document, dict) else None


class RunManager:
    """Starts, follows, aborts and lists runs (module docstring).

    Args:
        runs_dir: where run directories go (and are listed from).
        live_rate_hz: frames a second of a run's live feed.
    """

    def __init__(self, runs_dir: Path, live_rate_hz: float = 20.0) -> None:
        self.runs_dir = runs_dir
        self.live_rate_hz = live_rate_hz
        self._lock = threading.Lock()
        self._active: ActiveRun | None = None
        self._runs: dict[str, ActiveRun] = {}

    # --- starting and stopping ------------------------------------------------------------------

    def start(self, mission: StagedMission, options: RunOptions) -> ActiveRun:
        """Validate, plan and start a run; it flies on a thread of its own.

        Raises:
            RunBusyError: another run is flying.
            UserError: a bad mission or option (one line each, the mission named as the client did).
        """
        with self._lock:
            if self._active is not None and self._active.flying:
                raise RunBusyError(
                    f"run {self._active.run_id} is flying: the service flies one run at a time "
                    "(abort it, or wait for it to land)."
                )
            run_id = self._new_id(mission.path.stem)
            out_dir = self.runs_dir / run_id
            try:
                watch = LinkWatch() if options.agents == "threads" else None
                forwarder = Forwarder(options.mavlink_out, allow_commands=options.mavlink_commands)
                wanted = (watch, forwarder if options.mavlink_out else None)
                taps = tuple(tap for tap in wanted if tap is not None)
                try:
                    supervisor = Supervisor(mission.path, out_dir, agents=options.agents, taps=taps)
                    scene = mission_scene(supervisor.mission, mission.shown_as)
                except BaseException:
                    forwarder.close()
                    raise
            except UserError as error:
                with contextlib.suppress(OSError):  # the directory claimed for it, still empty
                    out_dir.rmdir()
                raise UserError(mission.shown(str(error))) from None
            feed = LiveFeed(run_id, supervisor, scene, watch, self.live_rate_hz)
            run = ActiveRun(run_id, supervisor, feed, forwarder)
            run.thread = threading.Thread(
                target=self._fly, args=(run, mission), name=f"run-{run_id}", daemon=True
            )
            self._active = run
            self._runs[run_id] = run
            feed.status = run.status
            feed.start()
            run.thread.start()
            return run

    def abort(self, run_id: str) -> ActiveRun:
        """Tell the swarm of a flying run to land now.

        Raises:
            KeyError: no such run of this service.
            RunBusyError: the run is not flying any more (nothing to abort).
        """
        run = self._runs[run_id]
        if not run.flying:
            raise RunBusyError(f"run {run_id} is not flying ({run.status}): there is nothing to abort.")
        run.status = run.feed.status = "aborting"
        run.supervisor.stop.set()
        return run

    def _fly(self, run: ActiveRun, mission: StagedMission) -> None:
        aborted = False
        try:
            with run.forwarder:
                result = run.supervisor.run()
            run.result = result
            aborted = run.supervisor.stop.is_set() and run.status == "aborting"
            run.reasons = list(result.reasons)
            run.status = "aborted" if aborted else ("ok" if result.ok else "failed")
        except UserError as error:
            run.reasons, run.status = [mission.shown(str(error))], "failed"
        except Exception as error:  # the service outlives a run that breaks: say what broke
            run.reasons, run.status = [f"the run stopped on an internal error: {error!r}"], "error"
        run.feed.finish(run.status, run.reasons)
        record = {
            "status": run.status,
            "ok": run.status == "ok",
            "reasons": run.reasons,
            "started_s": run.started_s,
            "ended_s": time.time(),
            "mission": mission.shown_as,
        }
        with contextlib.suppress(OSError):
            (run.supervisor.out_dir / SERVICE_FILENAME).write_text(json.dumps(record, indent=1))

    def _new_id(self, stem: str) -> str:
        """A fresh run id, ``<time>-<mission>`` then ``-2``, ``-3``..., whose directory is created
        now: the name is the service's from then on, so no other run (a ``swarm-gcs run --out``
        meanwhile) writes into it (a run directory never holds two runs: gcs.run.run_directory).

        Raises:
            UserError: the runs folder cannot be written.
        """
        base = time.strftime("%Y%m%d-%H%M%S-") + re.sub(r"[^A-Za-z0-9._-]", "-", stem)[:80]
        run_id, n = base, 1
        while True:
            if run_id not in self._runs:
                try:
                    (self.runs_dir / run_id).mkdir(parents=True)
                    return run_id
                except FileExistsError:
                    pass
                except OSError as error:
                    raise UserError(
                        f"runs folder {self.runs_dir}: cannot create a run directory in it "
                        f"({error.strerror or error})."
                    ) from None
            n += 1
            run_id = f"{base}-{n}"

    # --- reading -------------------------------------------------------------------------------

    def active(self) -> ActiveRun | None:
        """The run flying now, or the last one the service started."""
        return self._active

    def live(self, run_id: str) -> ActiveRun | None:
        """The service's own run of that id (it has a live feed), or None."""
        return self._runs.get(run_id)

    def run_dir(self, run_id: str) -> Path:
        """The directory of a run, past or present.

        Raises:
            KeyError: no such run in the runs folder.
        """
        if not _RUN_ID.match(run_id):
            raise KeyError(run_id)
        path = self.runs_dir / run_id
        if not (path / "mission.yaml").is_file():
            raise KeyError(run_id)
        return path

    def describe(self, run_id: str) -> dict:
        """Everything the service says of one run: status, verdict, metrics, files.

        Raises:
            KeyError: no such run.
        """
        run = self._runs.get(run_id)
        if run is not None and run.flying:
            path = run.supervisor.out_dir
            summary = {
                "id": run_id,
                "status": run.status,
                "ok": None,
                "reasons": [],
                "started_s": run.started_s,
                "mission": None,
                "has_metrics": False,
            }
        else:
            path = self.run_dir(run_id)
            summary = run_summary(path)
        summary["metrics"] = _read_json(path / "metrics.json")
        summary["files"] = sorted(p.name for p in path.iterdir() if p.is_file()) if path.is_dir() else []
        return summary

    def list_runs(self) -> list[dict]:
        """Every run directory in the runs folder, newest first."""
        if not self.runs_dir.is_dir():
            return []
        found = []
        for path in self.runs_dir.iterdir():
            if (path / "mission.yaml").is_file():
                summary = run_summary(path)
                run = self._runs.get(path.name)
                if run is not None and run.flying:
                    summary["status"] = run.status
                found.append(summary)
        return sorted(found, key=lambda s: s["started_s"], reverse=True)
