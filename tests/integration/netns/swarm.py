"""A mission flown by agents on several hosts of a :class:`~tests.integration.netns.lab.Lab`.

* The built-in simulator runs in the machine's own namespace, serving on every address, so each
  host reaches its vehicles over its own clean radio link (``10.78.<host>.1``).
* The supervisor runs there too, its zenoh session listening on the lab network's
  ``tls/10.77.0.1:<port>`` only.
* Each host runs one ``swarm-gcs agent`` process (the supervisor's own process runner, the command
  started inside the host's namespace with ``ip netns exec``) for a block of vehicles; its zenoh
  session connects to the supervisor's endpoint and, told of the other hosts' sessions by zenoh's
  gossip, to them directly (peer mode, TLS on ephemeral ports of every interface: the secured
  default when a session connects to another host). No relay: zenoh's own peer mesh.

The channel is secured with mutual TLS (certificates made for the run, ``certs.py``), since
without security every session would be bound to loopback and the hosts could not meet.

:class:`StateAges` samples how old each vehicle's newest state is as the supervisor's session holds
it: that session is a member on the lab's network like the agents' (its host's sending is not
shaped, what it receives crossed the senders' shaped links as an agent's does), so the figure is
the staleness the network gives an agent, measured outside the agents.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from gcs.agents.agent import AgentSettings
from gcs.agents.runner import AgentRunner, ProcessAgents
from gcs.run.supervisor import RunResult, Supervisor
from protocols.mission import Mission, load_mission
from tests.integration.channel.certs import issue, make_authority
from tests.integration.channel.conftest import free_tcp_port
from tests.integration.netns.lab import SUPERVISOR_ADDRESS, Lab

_READY_TIMEOUT_S = 30.0
MEMBER_CN = "swarm-member"
VEHICLE_LOSS_S = 1.0
SITL_MODEL = {"mass_kg": 0.26, "max_thrust_n": 7.7}  # the built-in SITL's airframe


class _HostAgents(ProcessAgents):
    """The supervisor's process runner, each group's command run inside its host's namespace."""

    def __init__(self, namespaces: dict[tuple[int, ...], str], *args: object) -> None:
        super().__init__(*args)  # type: ignore[arg-type]
        self._namespaces = namespaces

    def _command(self, sysids: tuple[int, ...]) -> list[str]:
        return ["ip", "netns", "exec", self._namespaces[sysids], *super()._command(sysids)]


@dataclass(frozen=True)
class HostsMode:
    """Agents on the lab's hosts: ``groups[i]`` runs in host ``i + 1``'s namespace (what the
    supervisor's ``agents_mode`` is asked for)."""

    lab: Lab
    groups: Sequence[tuple[int, ...]]
    kind: str = "processes"

    def runner(
        self, mission_path: Path, _mission: Mission, settings: dict[int, AgentSettings], stop: threading.Event
    ) -> AgentRunner:
        namespaces = {group: self.lab.namespace(host) for host, group in enumerate(self.groups, start=1)}
        return _HostAgents(namespaces, mission_path, settings, stop, list(self.groups))


class Simulator:
    """The built-in SITL for a mission's vehicles, serving on every address (a context manager)."""

    def __init__(self, mission_path: Path, out_dir: Path) -> None:
        mission = load_mission(mission_path)
        world = out_dir / "world.json"
        world.write_text(mission.world().model_dump_json(indent=2))
        timing = mission.timing
        command = [
            sys.executable, "-m", "gcs.cli", "sitl",
            "--count", str(len(mission.vehicles)),
            "--world", str(world),
            "--clock", timing.clock,
            "--speedup", repr(timing.speed_up),
            "--bind", "0.0.0.0",
            "--tcp-base-port", "0",
            "--physics-step-us", str(timing.physics_step_us),
            "--control-period-us", str(timing.control_period_us),
            "--seed", str(timing.seed),
        ]  # fmt: skip
        self._log = (out_dir / "sitl.log").open("wb")
        self.process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=self._log, text=True)
        self.ports: dict[int, int] = {}
        assert self.process.stdout is not None
        for line in self.process.stdout:
            words = line.split()
            if words[:1] == ["vehicle"]:
                self.ports[int(words[1])] = int(words[2].rsplit(":", 1)[1])
            elif words == ["ready"]:
                # Keep reading what it prints later, so that a full pipe never blocks it.
                threading.Thread(target=self.process.stdout.read, daemon=True).start()
                return
        raise RuntimeError(f"the simulator stopped before it was ready (see {out_dir / 'sitl.log'})")

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.process.terminate()
        self.process.wait(timeout=30)
        self._log.close()
        if self.process.stdout is not None:
            self.process.stdout.close()


def secured_mission(source: Path, directory: Path, lab: Lab, groups: Sequence[tuple[int, ...]]) -> Path:
    """A copy of ``source`` in real time, on the lab: TLS secrets, the supervisor's endpoint on the
    lab network, and each vehicle's connection through its host's radio (filled in by :func:`fly`)."""
    authority = make_authority(directory)
    cert, key = issue(authority, directory, MEMBER_CN)
    secrets = directory / "secrets.yaml"
    secrets.write_text(
        yaml.safe_dump(
            {
                "tls": {
                    "root_ca_certificate": authority.cert_path.name,
                    "certificate": cert.name,
                    "private_key": key.name,
                },
                "members": {"cert_common_names": [MEMBER_CN]},
            }
        )
    )
    document = yaml.safe_load(source.read_text())
    document["timing"]["clock"] = "realtime"
    document["timing"]["speed_up"] = 1.0
    document["outputs"]["plots"] = False
    # The machine these figures come from is shared (2 cores, load 8-10): its processes stall for
    # 0.4 s at times, and the default 0.4 s of vehicle silence then ends flights whatever the
    # network does. 1 s keeps the figures about the network.
    document["safety"]["vehicle_loss_s"] = VEHICLE_LOSS_S
    document["zenoh"] = {"listen": [f"tls/{SUPERVISOR_ADDRESS}:{free_tcp_port()}"], "secrets": secrets.name}
    path = directory / f"{source.stem}-hosts.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


class StateAges:
    """Every :data:`PERIOD_S`, the age (swarm clock, s) of each vehicle's newest state in the
    supervisor's session, while a run flies (see the module docstring)."""

    PERIOD_S = 0.01

    def __init__(self) -> None:
        self.samples: list[tuple[float, int, float]] = []  # (swarm time s, sysid, age s)
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, supervisor: Supervisor) -> None:
        self._thread = threading.Thread(target=self._sample, args=(supervisor,), daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)

    def _sample(self, supervisor: Supervisor) -> None:
        # The swarm clock of a real-time run is CLOCK_MONOTONIC, which every namespace shares.
        while not self._done.wait(self.PERIOD_S):
            channel = supervisor.channel
            if channel is None:
                continue
            for sysid in supervisor.sysids:
                entry = channel.latest(sysid)
                if entry is not None:
                    now_s = time.monotonic()
                    self.samples.append((now_s, sysid, now_s - entry[0].t_us * 1e-6))

    def write_csv(self, path: Path) -> None:
        """The samples, one ``t_s,sysid,age_s`` line each (for a look by hand)."""
        path.write_text("t_s,sysid,age_s\n" + "".join(f"{t:.4f},{i},{a:.4f}\n" for t, i, a in self.samples))

    def worst_s(self, start_s: float, end_s: float) -> dict[int, float]:
        """The oldest each vehicle's newest state was between swarm times ``start_s`` and ``end_s``."""
        worst: dict[int, float] = {}
        for t_s, sysid, age_s in self.samples:
            if start_s <= t_s <= end_s:
                worst[sysid] = max(worst.get(sysid, 0.0), age_s)
        return worst


def fly(
    mission_path: Path,
    out_dir: Path,
    lab: Lab,
    groups: Sequence[tuple[int, ...]],
    ages: StateAges | None = None,
) -> RunResult:
    """Fly ``mission_path`` (see :func:`secured_mission`) with ``groups[i]`` on host ``i + 1``;
    ``ages``, if given, samples the states' ages during the run."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with Simulator(mission_path, out_dir) as simulator:
        document = yaml.safe_load(mission_path.read_text())
        host_of = {sysid: host for host, group in enumerate(groups, start=1) for sysid in group}
        for vehicle in document["vehicles"]:
            sysid = vehicle["system_id"]
            vehicle["connection"] = f"tcp:{lab.radio_gateway(host_of[sysid])}:{simulator.ports[sysid]}"
            vehicle.setdefault("model", SITL_MODEL)  # attached like a real autopilot: say what it is
        flown = mission_path.with_name(f"{mission_path.stem}-flown.yaml")
        flown.write_text(yaml.safe_dump(document))
        supervisor = Supervisor(flown, out_dir / "run")
        supervisor.agents_mode = HostsMode(lab, groups)  # type: ignore[assignment]
        if ages is None:
            return supervisor.run()
        ages.start(supervisor)
        try:
            return supervisor.run()
        finally:
            ages.stop()
