"""Real ArduCopter SITL instances for tests: started in parallel, placed as a mission says, always stopped.

ArduPilot's Copter firmware built for SITL (``../shared/autopilots/ardupilot/arducopter``, or the
file the environment variable ``SWARM_GCS_ARDUCOPTER`` names; its README says how it behaves) is
run as one process per vehicle, each in its own temporary working directory (it writes
``eeprom.bin`` and ``logs/`` there) and its own process group, so that stopping it stops
everything it started. Instance ``-I K`` serves MAVLink 2 on TCP ``5760 + 10 K`` (SERIAL0, the
GCS's port), ``5762 + 10 K`` and ``5763 + 10 K`` (SERIAL1/2: a monitor, a "pilot"), and listens on
UDP ``5501 + 10 K`` for RC input. It starts its simulation, and so its clock (``time_boot_ms``),
only once a client connects to SERIAL0: :meth:`ArduPilotSwarm.start` connects and lets go
("kicks" it) so that every vehicle boots at once, or ``stagger_s`` apart so that their clocks
differ; the GCS connects to the same port afterwards.

Where a vehicle stands: its mission ``initial_position_m`` (ENU metres in the mission frame)
turned into a WGS84 home with :func:`pymap3d.enu2geodetic` from the mission frame's geodetic
origin, and its ``initial_yaw_deg`` (the paper's convention, 0 faces east) into the compass
heading ArduPilot's ``--home`` takes (0 faces north, clockwise).

Typical use (the fixtures of ``tests/integration/ardupilot/conftest.py`` wrap it)::

    with ArduPilotSwarm([InstanceSpec(1, "L", (0, 0, 0), role="leader")]) as swarm:
        readiness = swarm.wait_ready(timeout_s=120)
        path = write_mission(tmp_path / "m.yaml", swarm.instances, origin=swarm.origin, ...)

Nothing here asserts timings: the machine is shared and noisy (benchmarks/ardupilot_boot.py
measures them).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pymap3d
import yaml

from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mission_models import GeodeticPoint

ARDUCOPTER_ENV = "SWARM_GCS_ARDUCOPTER"
REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_ARDUCOPTER = REPO_ROOT.parent / "shared" / "autopilots" / "ardupilot" / "arducopter"
PARM_FILE_NAME = "copter.parm"  # ArduPilot's SITL quad defaults, beside the binary

LOCALHOST = "127.0.0.1"
SERIAL0_BASE_PORT = 5760  # TCP, + 10 K: the GCS's port; the simulation waits for a client here
SERIAL1_OFFSET = 2  # 5762 + 10 K: a monitor beside the GCS
SERIAL2_OFFSET = 3  # 5763 + 10 K: a third client (a "pilot", a parameter tool)
RC_INPUT_UDP_BASE_PORT = 5501  # UDP, + 10 K: SITL's RC input
PORT_STRIDE = 10
# Instances 0..3 are taken by hand-run experiments on this machine (ports 5760..5793); the tests
# look for free instance numbers from here up.
DEFAULT_BASE_INSTANCE = 4
MAX_INSTANCE = 200

# The SITL quad (README, measured with GUID_OPTIONS 8): 3.0 kg, hover at about 0.36 of full thrust,
# so about 3.0 * 9.80665 / 0.36 = 81.7 N of maximum thrust.
QUAD_MASS_KG = 3.0
QUAD_MAX_THRUST_N = 81.0
# ArduPilot's SITL default field (CMAC, Canberra), the origin when a test gives none.
DEFAULT_ORIGIN = GeodeticPoint(lat_deg=-35.363261, lon_deg=149.165230, alt_m=584.0)

PREARM_HEALTH_BIT = mavlink.MAV_SYS_STATUS_PREARM_CHECK  # 0x10000000 in SYS_STATUS health
READY_POSITION_TOLERANCE_M = 0.5
# Streams a readiness watcher asks for on its own channel (rates are per channel: the GCS's
# SERIAL0 rates are not touched).
READINESS_STREAMS_HZ = {
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 1.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 2.0,
}
# The EKF has an absolute horizontal position (it uses GPS). Measured: the pre-arm bit alone is
# healthy from about 23 s after boot in STABILIZE, but GUIDED arming is refused ("Arm: Need
# Position Estimate") until the EKF uses GPS at about 42 s; this flag comes with that.
EKF_ABSOLUTE_POSITION_FLAG = mavlink.EKF_POS_HORIZ_ABS
_PORT_TIMEOUT_S = 15.0  # from spawning to SERIAL0 listening (measured: well under 1 s)
_STOP_TIMEOUT_S = 5.0


def arducopter_binary() -> Path:
    """The ArduCopter SITL binary: ``$SWARM_GCS_ARDUCOPTER``, else the shared build beside the clone."""
    configured = os.environ.get(ARDUCOPTER_ENV)
    return Path(configured).expanduser() if configured else DEFAULT_ARDUCOPTER


def missing_reason(binary: Path | None = None) -> str | None:
    """Why the binary (default :func:`arducopter_binary`) cannot be run, or None when it can."""
    binary = binary or arducopter_binary()
    if not binary.is_file():
        problem = "does not exist"
    elif not os.access(binary, os.X_OK):
        problem = "is not executable"
    elif not (binary.parent / PARM_FILE_NAME).is_file():
        return f"ArduCopter SITL parameter file {binary.parent / PARM_FILE_NAME} does not exist"
    else:
        return None
    return (
        f"ArduCopter SITL binary {binary} {problem}; set {ARDUCOPTER_ENV} to an arducopter built "
        f"with `./waf configure --board sitl && ./waf copter`"
    )


def require_arducopter() -> Path:
    """The binary, or ``pytest.skip`` naming the path and the variable (for fixtures)."""
    import pytest

    reason = missing_reason()
    if reason is not None:
        pytest.skip(reason)
    return arducopter_binary()


def home_of(origin: GeodeticPoint, position_enu_m: Sequence[float]) -> GeodeticPoint:
    """The WGS84 point at ``position_enu_m`` (ENU metres) from the mission frame's origin."""
    east, north, up = (float(value) for value in position_enu_m)
    lat, lon, alt = pymap3d.enu2geodetic(east, north, up, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return GeodeticPoint(lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt))


def enu_error_m(origin: GeodeticPoint, point: GeodeticPoint, position_enu_m: Sequence[float]) -> float:
    """Distance (m) between a WGS84 point and where ``position_enu_m`` is in the mission frame."""
    east, north, up = pymap3d.geodetic2enu(
        point.lat_deg, point.lon_deg, point.alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m
    )
    return float(sum((a - b) ** 2 for a, b in zip((east, north, up), position_enu_m, strict=True)) ** 0.5)


def compass_heading_deg(paper_yaw_deg: float) -> float:
    """ArduPilot's ``--home`` heading (0 north, clockwise) of a paper yaw (0 east, counter-clockwise)."""
    return (90.0 - paper_yaw_deg) % 360.0


@dataclass(frozen=True)
class InstanceSpec:
    """One vehicle to start.

    Attributes:
        sysid: its MAVLink system id (``--sysid``).
        name: its mission name.
        position_enu_m: where it stands, ENU metres in the mission frame (its ``initial_position_m``).
        role: its mission role.
        yaw_deg: its start heading, the paper's convention (``initial_yaw_deg``).
        params: parameters set at boot, layered over copter.parm through a generated .parm file
            (e.g. ``{"GUID_OPTIONS": 8}``).
    """

    sysid: int
    name: str
    position_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    role: str = "follower"
    yaw_deg: float = 0.0
    params: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ArduPilotInstance:
    """A running ArduCopter SITL process.

    Attributes:
        spec: what was asked for.
        instance: its ``-I`` number K.
        home: where it stands (WGS84), as given to ``--home``.
        workdir: its temporary working directory (removed at stop).
        pid: its process id (also its process group id).
        kicked_at_s: ``time.monotonic()`` when its simulation was started (its boot).
    """

    spec: InstanceSpec
    instance: int
    home: GeodeticPoint
    workdir: Path
    pid: int
    kicked_at_s: float

    @property
    def sysid(self) -> int:
        return self.spec.sysid

    @property
    def port(self) -> int:
        """SERIAL0, the GCS's TCP port."""
        return SERIAL0_BASE_PORT + PORT_STRIDE * self.instance

    @property
    def monitor_port(self) -> int:
        """SERIAL1, a second client's TCP port (the readiness watcher, a monitor)."""
        return self.port + SERIAL1_OFFSET

    @property
    def extra_port(self) -> int:
        """SERIAL2, a third client's TCP port."""
        return self.port + SERIAL2_OFFSET

    @property
    def connection(self) -> str:
        """The pymavlink connection string the mission gives this vehicle."""
        return f"tcp:{LOCALHOST}:{self.port}"

    @property
    def monitor_connection(self) -> str:
        return f"tcp:{LOCALHOST}:{self.monitor_port}"


@dataclass(frozen=True)
class Readiness:
    """What a vehicle reported when it became ready to arm (see :meth:`ArduPilotSwarm.wait_ready`).

    Attributes:
        sysid: the system id its HEARTBEAT carried.
        wall_s: wall-clock seconds from its kick (boot) to ready.
        time_boot_ms: its own clock then (SYS_STATUS's arrival, GLOBAL_POSITION_INT's stamp).
        origin: its EKF origin (GPS_GLOBAL_ORIGIN).
        position: its GLOBAL_POSITION_INT position then.
        position_error_m: distance of that position from its home (m).
    """

    sysid: int
    wall_s: float
    time_boot_ms: int
    origin: GeodeticPoint
    position: GeodeticPoint
    position_error_m: float


def _port_free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as probe:
        if kind == socket.SOCK_STREAM:  # as arducopter binds: a connection in TIME_WAIT does not count
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def instance_free(instance: int) -> bool:
    """No one (another test, another engineer's SITL) holds instance K's ports right now."""
    tcp = [
        SERIAL0_BASE_PORT + PORT_STRIDE * instance + offset for offset in (0, SERIAL1_OFFSET, SERIAL2_OFFSET)
    ]
    return all(_port_free(port, socket.SOCK_STREAM) for port in tcp) and _port_free(
        RC_INPUT_UDP_BASE_PORT + PORT_STRIDE * instance, socket.SOCK_DGRAM
    )


def _die_with_parent_prefix() -> list[str]:
    """A command prefix that makes the child die with the thread that spawns it (PR_SET_PDEATHSIG).

    util-linux ``setpriv`` sets it and execs the autopilot (same pid), so that a test run killed
    outright (``kill -9``, a timeout's ``os._exit``) takes its autopilots along; without
    ``setpriv``, stop() and the atexit hook are what stop them.
    """
    setpriv = shutil.which("setpriv")
    return [setpriv, "--pdeathsig", "KILL", "--"] if setpriv else []


def _write_parm(path: Path, params: Mapping[str, float]) -> Path:
    path.write_text("".join(f"{name} {float(value):g}\n" for name, value in params.items()))
    return path


class ArduPilotSwarm:
    """N ArduCopter SITL processes started together and stopped together (a context manager).

    Args:
        specs: the vehicles, one process each.
        origin: the mission frame's geodetic origin the homes are computed from.
        speedup: ``--speedup`` (physics faster than real time, on each process's own clock).
        stagger_s: wall seconds between one vehicle's boot and the next's (their clocks then differ
            by about that much).
        base_instance: the lowest instance number K to try; taken ones are skipped.
        binary: the arducopter binary (default :func:`arducopter_binary`).
        extra_params: parameters for every vehicle, under each spec's own.
        kick: start the simulations (else the first client to connect to SERIAL0 does).
    """

    def __init__(
        self,
        specs: Sequence[InstanceSpec],
        *,
        origin: GeodeticPoint = DEFAULT_ORIGIN,
        speedup: float = 1.0,
        stagger_s: float = 0.0,
        base_instance: int = DEFAULT_BASE_INSTANCE,
        binary: Path | None = None,
        extra_params: Mapping[str, float] | None = None,
        kick: bool = True,
    ) -> None:
        if len({spec.sysid for spec in specs}) != len(specs):
            raise ValueError(f"system ids must differ: {[spec.sysid for spec in specs]}")
        self.specs = list(specs)
        self.origin = origin
        self.speedup = speedup
        self.stagger_s = stagger_s
        self.base_instance = base_instance
        self.binary = binary or arducopter_binary()
        self.extra_params = dict(extra_params or {})
        self.kick = kick
        self.instances: list[ArduPilotInstance] = []
        self._processes: list[tuple[subprocess.Popen[bytes], Path]] = []
        self._lock = threading.Lock()

    # --- life cycle ---------------------------------------------------------------------------

    def __enter__(self) -> ArduPilotSwarm:
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    def start(self) -> list[ArduPilotInstance]:
        """Spawn every process, wait until each listens, then kick them (``stagger_s`` apart)."""
        reason = missing_reason(self.binary)
        if reason is not None:
            raise FileNotFoundError(reason)
        _LIVE.add(self)
        spawned = []
        candidate = self.base_instance
        for spec in self.specs:
            candidate = self._free_instance(candidate)
            home = home_of(self.origin, spec.position_enu_m)
            spawned.append((spec, candidate, home, self._spawn(spec, candidate, home)))
            candidate += 1
        for _spec, instance, _home, (process, workdir) in spawned:
            self._wait_listening(process, workdir, SERIAL0_BASE_PORT + PORT_STRIDE * instance)
        next_kick_s = time.monotonic()
        for spec, instance, home, (process, workdir) in spawned:
            kicked_at_s = time.monotonic()
            if self.kick:
                time.sleep(max(0.0, next_kick_s - kicked_at_s))
                kicked_at_s = time.monotonic()  # its clock starts now (the kick takes about 1 s)
                next_kick_s = kicked_at_s + self.stagger_s
                _kick(SERIAL0_BASE_PORT + PORT_STRIDE * instance)
            self.instances.append(ArduPilotInstance(spec, instance, home, workdir, process.pid, kicked_at_s))
        return self.instances

    def stop(self) -> None:
        """Kill every process group, wait for it, remove the working directories (idempotent)."""
        with self._lock:
            processes, self._processes = self._processes, []
        for process, _workdir in processes:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGTERM)
        deadline = time.monotonic() + _STOP_TIMEOUT_S
        for process, _workdir in processes:
            try:
                process.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signal.SIGKILL)
                process.wait()
            # Anything it forked is in its group: make sure nothing of it outlives the test.
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
        for _process, workdir in processes:
            shutil.rmtree(workdir, ignore_errors=True)
        _LIVE.discard(self)

    def alive(self) -> list[int]:
        """System ids whose process still runs."""
        by_pid = {instance.pid: instance.sysid for instance in self.instances}
        return [by_pid[p.pid] for p, _ in self._processes if p.poll() is None and p.pid in by_pid]

    def instance(self, sysid: int) -> ArduPilotInstance:
        """The running instance of a system id."""
        for instance in self.instances:
            if instance.sysid == sysid:
                return instance
        raise KeyError(f"no ArduPilot instance with system id {sysid}")

    # --- readiness ----------------------------------------------------------------------------

    def wait_ready(
        self, timeout_s: float = 120.0, sysids: Iterable[int] | None = None
    ) -> dict[int, Readiness]:
        """Watch every vehicle on its monitor port until it is ready to arm, in parallel.

        Ready: GPS_GLOBAL_ORIGIN received (the EKF origin is set), the latest SYS_STATUS has the
        pre-arm health bit, the latest EKF_STATUS_REPORT has an absolute horizontal position (so
        that GUIDED, not only STABILIZE, may arm), GLOBAL_POSITION_INT within 0.5 m of its home and
        its HEARTBEAT carries its system id. Raises TimeoutError naming the vehicles that were not,
        and what they lacked.
        """
        wanted = [self.instance(s) for s in sysids] if sysids is not None else list(self.instances)
        watchers = [_ReadinessWatch(instance, self.origin) for instance in wanted]
        deadline = time.monotonic() + timeout_s
        try:
            while time.monotonic() < deadline and not all(w.result for w in watchers):
                for watcher in watchers:
                    if watcher.result is None:
                        watcher.pump()
                time.sleep(0.02)
        finally:
            for watcher in watchers:
                watcher.close()
        missing = [w for w in watchers if w.result is None]
        if missing:
            raise TimeoutError(
                f"ArduPilot vehicles not ready after {timeout_s:.0f} s: "
                + "; ".join(f"sysid {w.instance.sysid} lacks {w.lacking()}" for w in missing)
            )
        return {w.instance.sysid: w.result for w in watchers if w.result is not None}

    # --- internals ----------------------------------------------------------------------------

    def _free_instance(self, start: int) -> int:
        for instance in range(start, MAX_INSTANCE):
            if instance_free(instance):
                return instance
        raise RuntimeError(f"no free ArduPilot instance number between {start} and {MAX_INSTANCE}")

    def _spawn(
        self, spec: InstanceSpec, instance: int, home: GeodeticPoint
    ) -> tuple[subprocess.Popen[bytes], Path]:
        workdir = Path(tempfile.mkdtemp(prefix=f"arducopter-{spec.sysid}-I{instance}-"))
        defaults = [str(self.binary.parent / PARM_FILE_NAME)]
        params = {**self.extra_params, **spec.params}
        if params:
            defaults.append(str(_write_parm(workdir / "extra.parm", params)))
        command = [
            *_die_with_parent_prefix(),
            str(self.binary),
            "--model", "quad",
            "--speedup", f"{self.speedup:g}",
            "--sysid", str(spec.sysid),
            "-I", str(instance),
            "--home", f"{home.lat_deg:.9f},{home.lon_deg:.9f},{home.alt_m:.3f},"
            f"{compass_heading_deg(spec.yaw_deg):g}",
            "--defaults", ",".join(defaults),
            "-w",
        ]  # fmt: skip
        (workdir / "command.txt").write_text(" ".join(command) + "\n")
        with open(workdir / "arducopter.out", "wb") as out:
            process = subprocess.Popen(
                command,
                cwd=workdir,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,  # its own process group, killed whole at stop
            )
        with self._lock:
            self._processes.append((process, workdir))
        return process, workdir

    def _wait_listening(self, process: subprocess.Popen[bytes], workdir: Path, port: int) -> None:
        deadline = time.monotonic() + _PORT_TIMEOUT_S
        marker = f"SERIAL0 on TCP port {port}"
        while time.monotonic() < deadline:
            if process.poll() is not None:
                raise RuntimeError(
                    f"arducopter in {workdir} exited with status {process.returncode}: "
                    + (workdir / "arducopter.out").read_text(errors="replace")[-2000:]
                )
            if marker in (workdir / "arducopter.out").read_text(errors="replace"):
                return
            time.sleep(0.02)
        raise TimeoutError(f"arducopter in {workdir} did not listen on TCP {port} within {_PORT_TIMEOUT_S} s")


def _kick(port: int, timeout_s: float = 15.0) -> None:
    """Start the simulation (and the vehicle's clock): connect to SERIAL0, stay until it talks, let go.

    Letting go early is not enough: the firmware sends a few bytes at once, then reopens SERIAL0
    during its start-up and waits for a client again (measured: stuck at "Waiting for
    connection" with nobody on SERIAL0). Once its main loop sends a HEARTBEAT (about 1 s after
    the connection) it no longer waits, and clients may come and go.
    """
    link = mavutil.mavlink_connection(
        f"tcp:{LOCALHOST}:{port}", source_system=254, source_component=195, retries=0
    )
    try:
        if link.wait_heartbeat(timeout=timeout_s) is None:
            raise TimeoutError(f"no HEARTBEAT on SERIAL0 (TCP {port}) within {timeout_s} s of connecting")
    finally:
        link.close()


class _ReadinessWatch:
    """One vehicle's readiness, read from its monitor port (SERIAL1) without blocking."""

    def __init__(self, instance: ArduPilotInstance, origin: GeodeticPoint) -> None:
        self.instance = instance
        self.origin = origin
        self.link: Any = None
        self.sysid_ok = False
        self.ekf_origin: GeodeticPoint | None = None
        self.prearm_ok = False
        self.ekf_position_ok = False
        self.position: GeodeticPoint | None = None
        self.position_boot_ms = 0
        self.result: Readiness | None = None

    def _connect(self) -> None:
        link = mavutil.mavlink_connection(
            self.instance.monitor_connection, source_system=254, source_component=191, retries=0
        )
        for msgid, rate_hz in READINESS_STREAMS_HZ.items():
            link.mav.command_long_send(
                self.instance.sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                msgid, 1e6 / rate_hz, 0, 0, 0, 0, 0,
            )  # fmt: skip
        self.link = link

    def pump(self) -> None:
        if self.link is None:
            self._connect()
        while (message := self.link.recv_match(blocking=False)) is not None:
            self._on(message)
        if (
            self.result is None
            and self.sysid_ok
            and self.ekf_origin
            and self.prearm_ok
            and self.ekf_position_ok
            and self.position
        ):
            error_m = enu_error_m(self.origin, self.position, self.instance.spec.position_enu_m)
            if error_m <= READY_POSITION_TOLERANCE_M:
                self.result = Readiness(
                    self.instance.sysid,
                    time.monotonic() - self.instance.kicked_at_s,
                    self.position_boot_ms,
                    self.ekf_origin,
                    self.position,
                    error_m,
                )

    def _on(self, message: Any) -> None:
        kind = message.get_type()
        if kind == "HEARTBEAT" and message.type != mavlink.MAV_TYPE_GCS:
            self.sysid_ok = message.get_srcSystem() == self.instance.sysid
        elif kind == "GPS_GLOBAL_ORIGIN":
            self.ekf_origin = GeodeticPoint(
                lat_deg=message.latitude * 1e-7,
                lon_deg=message.longitude * 1e-7,
                alt_m=message.altitude * 1e-3,
            )
        elif kind == "SYS_STATUS":
            self.prearm_ok = bool(message.onboard_control_sensors_health & PREARM_HEALTH_BIT)
        elif kind == "EKF_STATUS_REPORT":
            self.ekf_position_ok = bool(message.flags & EKF_ABSOLUTE_POSITION_FLAG)
        elif kind == "GLOBAL_POSITION_INT":
            self.position = GeodeticPoint(
                lat_deg=message.lat * 1e-7, lon_deg=message.lon * 1e-7, alt_m=message.alt * 1e-3
            )
            self.position_boot_ms = int(message.time_boot_ms)

    def lacking(self) -> str:
        lacks = [
            name
            for name, ok in (
                ("its HEARTBEAT with that system id", self.sysid_ok),
                ("GPS_GLOBAL_ORIGIN", self.ekf_origin is not None),
                ("the SYS_STATUS pre-arm health bit", self.prearm_ok),
                ("an EKF absolute position (EKF_STATUS_REPORT)", self.ekf_position_ok),
                ("GLOBAL_POSITION_INT", self.position is not None),
            )
            if not ok
        ]
        if not lacks and self.position is not None:
            error_m = enu_error_m(self.origin, self.position, self.instance.spec.position_enu_m)
            lacks.append(f"a position within {READY_POSITION_TOLERANCE_M} m of home (off by {error_m:.2f} m)")
        return ", ".join(lacks)

    def close(self) -> None:
        if self.link is not None:
            with contextlib.suppress(OSError):
                self.link.close()
            self.link = None


# Swarms not yet stopped: stopped at interpreter exit, in case a caller forgot (belt and braces;
# the processes also die with this one through PR_SET_PDEATHSIG).
_LIVE: set[ArduPilotSwarm] = set()


@atexit.register
def _stop_all() -> None:
    for swarm in list(_LIVE):
        swarm.stop()


@contextlib.contextmanager
def ardupilot_swarm(specs: Sequence[InstanceSpec], **options: Any) -> Iterator[ArduPilotSwarm]:
    """:class:`ArduPilotSwarm` as a context manager function (stopped on any exit, Ctrl-C included)."""
    with ArduPilotSwarm(specs, **options) as swarm:
        yield swarm


# --- missions for these vehicles --------------------------------------------------------------


def specs_from_mission(
    mission: Mapping[str, Any], params: Mapping[str, float] | None = None
) -> list[InstanceSpec]:
    """One spec per vehicle of a mission document (a dict as read from YAML): its name, role, start."""
    return [
        InstanceSpec(
            sysid=int(vehicle["system_id"]),
            name=str(vehicle["name"]),
            position_enu_m=tuple(float(v) for v in vehicle["initial_position_m"]),
            role=str(vehicle.get("role", "follower")),
            yaw_deg=float(vehicle.get("initial_yaw_deg", 0.0)),
            params=dict(params or {}),
        )
        for vehicle in mission["vehicles"]
    ]


def load_document(path: Path) -> dict[str, Any]:
    """A mission file as a plain dict (to copy a paper mission's sections)."""
    return yaml.safe_load(Path(path).read_text())


def mission_document(
    instances: Sequence[ArduPilotInstance],
    *,
    origin: GeodeticPoint,
    base: Mapping[str, Any] | None = None,
    **sections: Any,
) -> dict[str, Any]:
    """A mission for running ArduPilot instances: ``base``'s sections, these vehicles, real time.

    Vehicles get their instance's connection; ``timing.clock`` is ``realtime``; ``vehicle_model``
    is the SITL quad's (3.0 kg, 81 N); ``frame.origin`` the origin the homes were computed from;
    ``autopilot.configure`` true (the GCS sets GUID_OPTIONS bit 3 itself). ``sections`` replace
    whole top-level sections afterwards (``reference={...}``, ``autopilot={...}``).
    """
    document: dict[str, Any] = {key: value for key, value in (base or {}).items() if key != "outputs"}
    document["vehicles"] = [
        {
            "system_id": instance.sysid,
            "name": instance.spec.name,
            "role": instance.spec.role,
            "connection": instance.connection,
            "initial_position_m": list(instance.spec.position_enu_m),
            "initial_yaw_deg": instance.spec.yaw_deg,
        }
        for instance in instances
    ]
    timing = dict(document.get("timing", {}))
    timing["clock"] = "realtime"
    timing.pop("physics_step_us", None)  # the autopilot's own, not ours
    document["timing"] = timing
    document["vehicle_model"] = {"mass_kg": QUAD_MASS_KG, "max_thrust_n": QUAD_MAX_THRUST_N}
    document["frame"] = {
        **document.get("frame", {}),
        "origin": {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m},
    }
    document["autopilot"] = {**document.get("autopilot", {}), "configure": True}
    document.update(sections)
    return document


def write_mission(path: Path, document: Mapping[str, Any]) -> Path:
    """Write a mission document as YAML; returns the path."""
    path = Path(path)
    path.write_text(yaml.safe_dump(dict(document), sort_keys=False))
    return path
