"""The built-in simulator as a child process of a mission run: ``swarm-gcs sitl`` started with the
mission's world and timing, its ``vehicle <sysid> tcp:...`` lines parsed, stopped at the end.

The child runs in its own session so that a Ctrl-C at the terminal reaches only the supervisor,
which lands the swarm before it stops the simulator. Its stderr goes to ``sitl.log`` in the run
directory.
"""

from __future__ import annotations

import contextlib
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from gcs.agents.agent import LOCKSTEP_SILENCE_FACTOR
from gcs.vehicle.link import mission_signing
from protocols.errors import UserError
from protocols.mission import Mission
from protocols.mission_models import SITL

_READY_TIMEOUT_S = 30.0
_STOP_TIMEOUT_S = 10.0
LOCKSTEP_IDLE_SPEEDUP = 1.0
"""Lockstep pace while no vehicle is under offboard control (before the start, while landing).

Real time keeps the preflight wall-clock budget of ``gcs.agents.agent.NOMINAL_START_T_US`` meaningful."""


def signing_arguments(mission: Mission) -> list[str]:
    """The simulator's signing options for the mission's ``sitl`` vehicles that sign their link.

    Each gets the key file its GCS link uses; one whose link is signed-only (``accept_unsigned``
    off) refuses unsigned frames too, as the GCS refuses them from it.
    """
    arguments: list[str] = []
    required: list[str] = []
    for vehicle in mission.vehicles:
        settings = mission_signing(mission, vehicle.system_id)
        if vehicle.connection != SITL or settings is None:
            continue
        arguments += ["--signing-key", f"{vehicle.system_id}={settings.key_file}"]
        if not settings.accept_unsigned:
            required.append(str(vehicle.system_id))
    return arguments + (["--signing-required", *required] if required else [])


def lockstep_grace_s(mission: Mission) -> float:
    """How long the simulator's lockstep waits for a vehicle's answer before it moves on without it.

    Half the wall-clock silence after which a lockstep GCS calls its own link lost, so the wait
    never reads as a lost link; it is CPU load, not the flight, that a longer wait absorbs: a
    vehicle left behind stops gating the clock and loses its setpoints, so a grace shorter than a
    starved process's stall turns load into a failsafe (docs/ARCHITECTURE.md, "Lockstep").
    """
    return mission.safety.link_loss_timeout_s * LOCKSTEP_SILENCE_FACTOR / 2.0


@dataclass
class SitlProcess:
    """A running ``swarm-gcs sitl`` child.

    Attributes:
        process: the child process.
        connections: pymavlink connection string of each simulated vehicle, by system id.
        log_path: where its stderr goes.
    """

    process: subprocess.Popen
    connections: dict[int, str]
    log_path: Path

    @classmethod
    def start(cls, mission: Mission, out_dir: Path) -> SitlProcess:
        """Start the simulator for the mission's ``sitl`` vehicles and wait for its ``ready`` line.

        Raises:
            UserError: the simulator exited or did not get ready in time (with its last words).
        """
        count = sum(1 for v in mission.vehicles if v.connection == SITL)
        world_path = out_dir / "world.json"
        world_path.write_text(mission.world().model_dump_json(indent=2))
        timing = mission.timing
        speedup = LOCKSTEP_IDLE_SPEEDUP if timing.clock == "lockstep" else timing.speed_up
        command = [
            sys.executable, "-m", "gcs.cli", "sitl",
            "--count", str(count),
            "--world", str(world_path),
            "--clock", timing.clock,
            "--speedup", repr(speedup),
            "--tcp-base-port", "0",
            "--physics-step-us", str(timing.physics_step_us),
            "--control-period-us", str(timing.control_period_us),
            "--seed", str(timing.seed),
            # A lockstep step waits for a slow GCS for half the wall-clock time a lockstep GCS
            # waits for a silent vehicle (LOCKSTEP_SILENCE_FACTOR link-loss timeouts): long enough
            # that a busy machine slows the run instead of skipping setpoints (at load 20-40 a
            # threads run's GCS stalled past the old 1 s, every vehicle's setpoints were skipped
            # and all four of S1 went into failsafe), short enough that a wait (no telemetry
            # meanwhile) never reads as a lost link.
            "--grace-s", repr(lockstep_grace_s(mission)),
        ]  # fmt: skip
        if timing.clock == "lockstep":
            # Every agent's preflight then starts at simulated time 0, whenever its process got
            # there: the nominal start is met however slowly a busy machine starts agent processes.
            command.append("--wait-for-clients")
        for sysid, silent_at_s in sorted(mission.silences().items()):
            command += ["--silence", f"{sysid}@{silent_at_s!r}"]
        command += signing_arguments(mission)
        log_path = out_dir / "sitl.log"
        with log_path.open("wb") as log:
            process = subprocess.Popen(
                command, stdout=subprocess.PIPE, stderr=log, stdin=subprocess.DEVNULL, start_new_session=True
            )
        sitl = cls(process, {}, log_path)
        try:
            sitl._read_banner(count)
        except BaseException:
            sitl.stop()
            raise
        return sitl

    def _read_banner(self, count: int) -> None:
        lines: queue.Queue[str | None] = queue.Queue()

        def pump() -> None:
            assert self.process.stdout is not None
            for raw in self.process.stdout:
                lines.put(raw.decode(errors="replace").strip())
            lines.put(None)

        threading.Thread(target=pump, name="sitl-stdout", daemon=True).start()
        deadline = time.monotonic() + _READY_TIMEOUT_S
        while True:
            try:
                line = lines.get(timeout=max(deadline - time.monotonic(), 0.0))
            except queue.Empty:
                raise UserError(f"The simulator was not ready within {_READY_TIMEOUT_S:g} s.") from None
            if line is None:
                raise UserError(f"The simulator stopped before it was ready: {self._last_words()}")
            words = line.split()
            if words[:1] == ["vehicle"] and len(words) >= 3:
                self.connections[int(words[1])] = words[2]
            elif line == "ready":
                if len(self.connections) != count:
                    raise UserError(f"The simulator reported {len(self.connections)} vehicles, not {count}.")
                return

    def _last_words(self) -> str:
        self.process.wait(timeout=_STOP_TIMEOUT_S)
        text = self.log_path.read_text(errors="replace").strip().splitlines()
        return text[-1] if text else f"exit status {self.process.returncode}"

    def stop(self) -> None:
        """Stop the simulator (SIGINT, then kill if it does not stop in time)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=_STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.stdout is not None:
            with contextlib.suppress(OSError):
                self.process.stdout.close()
