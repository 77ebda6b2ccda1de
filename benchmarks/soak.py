"""The soak: 16 vehicles on the built-in SITL in real time for an hour, a fault every few minutes.

Run by hand (never in the suite; the full form takes the hour it flies, plus the metrics):

    nohup python benchmarks/soak.py --out /tmp/soak/hour --rt-priority 10 > /tmp/soak/hour.log 2>&1 &
    python benchmarks/soak.py --duration-s 200 --fault-every-s 60 --rt-priority 10 --out /tmp/soak/short
    python benchmarks/soak.py --analyse /tmp/soak/hour          # the figures again, from the files

Real time is judged by the wall clock: on a shared, loaded host the flight's processes need the
real-time scheduling class (``--rt-priority``, ``chrt --rr``, as root), or healthy vehicles are
found lost within a minute (docs/RESILIENCE.md, "Soak"). ``--nice`` and ``--vehicle-loss-s``
are the weaker remedies tried before it.

One continuous mission (``swarm-gcs run``, real-time clock): a 4 × 4 grid on ``nearest_k: 4``
flies a 60 m square at 5 m, lap after lap, for ``--duration-s``, then lands at the start. Every
``--fault-every-s`` a fault, in turn: a follower silenced, a gust, the leader silenced (a new
leader is elected), two followers silenced 1 s apart (one burst), the agent process of a
follower killed (``--agents processes`` only; a step gust otherwise), a second gust. Silences
are the mission's ``faults`` (the SITL's dead radio); gusts its ``wind.gusts``; the kill is a
SIGKILL this script sends to the ``swarm-gcs agent --vehicle N`` process.

Why the faults pick their vehicles by geometry: a silenced vehicle hovers where it went quiet,
then lands (the SITL's setpoint-loss failsafe), and nothing steers the survivors round it
(docs/RESILIENCE.md, "Limits"). A vehicle with survivors behind it on the leg being flown would
be flown into. So each fault is placed at the middle of a leg (±20 s of slack for the start of
the reference and the simulator's clock) and silences only vehicles with no survivor behind
them in their lane; the leader only on the legs where it is at the rear. The leader in force is
predicted by the product's own pure rules (``gcs.core.election``, ``gcs.core.topology_repair``)
and checked against the logged epochs afterwards.

What it measures, from the run directory and /proc, never from the controller's belief:

* every tlog: per (system id, component id), MAVLink sequence numbers contiguous mod 256
  (lost = the skipped numbers, duplicated = a repeated number), the largest interval between
  records and between LOCAL_POSITION_NED samples (``time_boot_ms``, the 50 Hz stream), counted
  against three stream periods, each vehicle's log judged up to its last record (a silenced
  vehicle's log ends at its silence). Both directions are logged: the vehicle's frames and the
  GCS's (its link's own sequence, system id 255), so a setpoint the link could not send shows as
  a gap in the GCS's sequence.
* memory: VmRSS of every process of the run (the supervisor with its agent threads, the SITL,
  agent processes) every ``--sample-s``; start, end, max and the least-squares slope per hour
  over the flight (the metrics computed after landing are reported apart);
* the faults: from ``metrics.json`` (its epochs, on the run's clock) and the silences placed on
  that clock by the vehicles' fitted boot times: when each loss was noticed and repaired after
  the silence, the new leader, the largest follower error after the repair and when the repaired
  epoch settled under 0.1 m; vehicles found lost that no fault silenced (false losses);
  collisions; the goal error of the last leader;
* the host's load average (1, 5, 15 min) with every memory sample.

Output: ``soak.json`` (everything), ``rss.csv`` (the samples), the mission as flown
(``mission.yaml``), the run directory (``run/``) and ``gcs.log`` (what ``swarm-gcs run`` printed),
all under ``--out``; a short summary is printed.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

from gcs.core.election import successors
from gcs.core.reference import LeaderReference
from gcs.core.topology_repair import repair
from gcs.flight.plan import reference_profile
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_frames import HEADER_V2, TLOG_STAMP_BYTES, read_tlog_frames
from protocols.mission import Mission

COUNT = 16
COLUMNS = 4
SPACING_M = 2.0
ALTITUDE_M = 5.0
SIDE_M = 60.0
LANE_M = 1.5  # a survivor within this of a silenced vehicle's line of travel would meet it
SLACK_S = 20.0  # a fault's distance from either end of its leg (the takeoff delay and clock drift)
TAKEOFF_DELAY_S = 8.0  # simulated time from the SITL's start to the reference's (measured: 8.0 s)
STREAM_PERIOD_S = 0.02  # LOCAL_POSITION_NED at 50 Hz
GAP_PERIODS = 3  # an interval longer than this many stream periods is a gap
LOCAL_POSITION_NED = 32
LANDING_S = 10.0  # from the land phase to the last disarm: 5 m at 1 m/s, then the disarm (rt1: 10.0 s)
FAULT_KINDS = ("follower", "gust", "leader", "two_followers", "agent_kill", "gust")


@dataclass
class Fault:
    """One fault of the soak, as planned.

    Attributes:
        kind: follower, leader, two_followers, agent_kill, gust or step_gust.
        t_s: simulated time (the SITL's clock, which starts before the reference) it begins.
        vehicles: the system ids it silences or whose agent it kills (none for a gust).
        leg: the leg of the square being flown then (north, east, south, west).
        leader_before: the leader in force before it, by the product's election rule.
    """

    kind: str
    t_s: float
    vehicles: list[int] = field(default_factory=list)
    leg: str = ""
    leader_before: int = 1


def slots_m() -> dict[int, np.ndarray]:
    """The grid's slots by system id: the leader at the north-east corner, rows to the south."""
    return {
        i + 1: np.array([-SPACING_M * (i % COLUMNS), -SPACING_M * (i // COLUMNS), 0.0]) for i in range(COUNT)
    }


LEGS = {"north": (0.0, 1.0), "east": (1.0, 0.0), "south": (0.0, -1.0), "west": (-1.0, 0.0)}
SQUARE = [(0.0, SIDE_M), (SIDE_M, SIDE_M), (SIDE_M, 0.0), (0.0, 0.0)]  # after the climb at (0, 0)


def at_rear(sysid: int, alive: set[int], leg: str) -> bool:
    """True when no survivor flies behind ``sysid`` in its lane on ``leg`` (module docstring)."""
    slots = slots_m()
    u = np.array(LEGS[leg])
    for other in alive - {sysid}:
        d = slots[other][:2] - slots[sysid][:2]
        behind = float(d @ u) < 0.0
        lateral = abs(float(d[0] * u[1] - d[1] * u[0]))
        if behind and lateral < LANE_M:
            return False
    return True


class SwarmModel:
    """Who flies and who leads after each planned loss, by the product's pure rules (one team)."""

    def __init__(self, edges: tuple[tuple[int, int], ...]) -> None:
        self.alive = set(range(1, COUNT + 1))
        self.leader = 1
        self.edges = tuple(sorted({(a, b) for a, b in edges} | {(b, a) for a, b in edges}))
        self.offsets = {s: tuple(p) for s, p in slots_m().items()}

    def lose(self, lost: set[int]) -> None:
        """Apply one loss epoch, as ``gcs.flight.loss.repair_epoch`` does."""
        team_of = {s: 0 for s in self.alive - lost}
        leaders = successors(dict.fromkeys(self.alive, 0), {0: self.leader}, self.edges, lost)
        if leaders[0] != self.leader:
            base = np.array(self.offsets[leaders[0]])
            self.offsets = {s: tuple(np.array(self.offsets[s]) - base) for s in team_of}
        self.leader = leaders[0]
        self.alive -= lost
        self.edges = repair(team_of, leaders, self.edges, self.offsets).edges


def leg_windows(mission: Mission, duration_s: float) -> list[tuple[float, float, str]]:
    """(start, end, leg) of every leg of the reference, in simulated time, the slack cut off."""
    reference = LeaderReference(
        [0.0, 0.0, 0.0],
        mission.reference.points_m(),
        reference_profile(mission),
        t0_s=TAKEOFF_DELAY_S,
        climb_altitude_m=mission.reference.climb_altitude_m,
    )
    windows: list[tuple[float, float, str]] = []
    legs = {tuple(u): name for name, u in LEGS.items()}
    start, current = 0.0, None
    for t in np.arange(TAKEOFF_DELAY_S, min(reference.end_s, duration_s), 0.5):
        v = reference.sample(float(t)).vel_enu_mps[:2]
        leg = legs.get(tuple(np.sign(np.round(v, 3)))) if np.linalg.norm(v) > 0.05 else None
        if leg != current:
            if current is not None and t - start > 2 * SLACK_S:
                windows.append((start + SLACK_S, float(t) - SLACK_S, current))
            start, current = float(t), leg
    return windows
    return windows


def plan_faults(
    mission: Mission, duration_s: float, every_s: float, kill_agents: bool, seed: int
) -> list[Fault]:
    """The faults, one every ``every_s`` from ``every_s`` on, each moved to the nearest leg fit for
    it (module docstring); a loss that no leg fits, or that would leave no majority, is skipped."""
    rng = np.random.default_rng(seed)
    windows = leg_windows(mission, duration_s)
    model = SwarmModel(mission.edges())
    faults: list[Fault] = []
    t = every_s
    slot = 0
    while t < duration_s - every_s / 2:
        kind = FAULT_KINDS[slot % len(FAULT_KINDS)]
        slot += 1
        if kind == "agent_kill" and not kill_agents:
            kind = "step_gust"
        fault = _place(kind, t, windows, model, rng)
        if fault is not None:
            if fault.vehicles:
                model.lose(set(fault.vehicles))
            faults.append(fault)
        t += every_s
    return faults


def _place(
    kind: str, t: float, windows: list[tuple[float, float, str]], model: SwarmModel, rng
) -> Fault | None:
    """The fault of ``kind`` at the first leg window ending after ``t``, or None."""
    if kind in ("gust", "step_gust"):
        return Fault(kind, t, leader_before=model.leader)
    needed = 2 if kind == "two_followers" else 1
    if len(model.alive) - needed <= len(model.alive) / 2 or len(model.alive) - needed < 3:
        return None
    for start, end, leg in windows:
        if end < t:
            continue
        at = max(t, start)
        if kind == "leader":
            if at_rear(model.leader, model.alive, leg):
                return Fault(kind, at, [model.leader], leg, model.leader)
            continue
        rear = sorted(s for s in model.alive - {model.leader} if at_rear(s, model.alive, leg))
        if len(rear) >= needed:
            chosen = sorted(int(s) for s in rng.choice(rear, size=needed, replace=False))
            return Fault(kind, at, chosen, leg, model.leader)
    return None


def soak_mission(
    duration_s: float, every_s: float, kill_agents: bool, seed: int, vehicle_loss_s: float | None = None
) -> tuple[dict, list[Fault]]:
    """The mission document and its faults; ``vehicle_loss_s`` None keeps the schema's default."""
    offsets = {f"V{s}": [float(v) for v in p] for s, p in slots_m().items()}
    lap_s = 4 * (SIDE_M + 1.0)  # a leg at 1 m/s plus its speed ramps, rest to rest
    laps = max(1, math.ceil((duration_s - TAKEOFF_DELAY_S) / lap_s))
    waypoints = [[x, y, ALTITUDE_M] for _ in range(laps) for x, y in SQUARE]
    document = {
        "swarm": "soak16",
        "vehicles": [
            {
                "system_id": s,
                "name": f"V{s}",
                "role": "leader" if s == 1 else "follower",
                "initial_position_m": offsets[f"V{s}"],
            }
            for s in range(1, COUNT + 1)
        ],
        "formations": {"grid": {"kind": "custom", "offsets_m": offsets}},
        "topology": {"kind": "nearest_k", "k": 4},
        "reference": {
            "waypoints_m": waypoints,
            "climb_altitude_m": ALTITUDE_M,
            "climb_speed_mps": 1.0,
            "cruise_speed_mps": 1.0,
            "acceptance_radius_m": 0.5,
        },
        "safety": {"geofence": {"min_m": [-20.0, -20.0, 0.0], "max_m": [80.0, 80.0, 20.0]}},
        "timing": {"clock": "realtime", "seed": seed, "time_limit_s": laps * lap_s + 300.0},
        "outputs": {"plots": False},
    }
    if vehicle_loss_s is not None:
        document["safety"]["vehicle_loss_s"] = vehicle_loss_s
    mission = Mission.model_validate(document)
    faults = plan_faults(mission, duration_s, every_s, kill_agents, seed)
    document["faults"] = [
        {"vehicle": f"V{s}", "silent_at_s": round(f.t_s + 1.0 * k, 3)}
        for f in faults
        if f.kind in ("follower", "leader", "two_followers")
        for k, s in enumerate(f.vehicles)
    ]
    document["wind"] = {"gusts": [_gust(f) for f in faults if f.kind.endswith("gust")]}
    return document, faults


def _gust(fault: Fault) -> dict:
    """A gust across the square for 5 s (1 − cos, (1, 1, 0.5) m/s at its peak: 1.5 m/s), or a step of
    (1.5, −1, 0) m/s (1.8 m/s) for 10 s."""
    if fault.kind == "step_gust":
        return {
            "start_s": fault.t_s,
            "end_s": fault.t_s + 10.0,
            "peak_mps": [1.5, -1.0, 0.0],
            "shape": "step",
        }
    return {
        "start_s": fault.t_s,
        "end_s": fault.t_s + 5.0,
        "peak_mps": [1.0, 1.0, 0.5],
        "shape": "one_minus_cosine",
    }


# --- the processes of the run and their memory -------------------------------------------------


def _children() -> dict[int, list[int]]:
    """Every process's children, from /proc (pid → child pids)."""
    tree: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        tree.setdefault(ppid, []).append(int(entry.name))
    return tree


def descendants(pid: int) -> list[int]:
    """``pid`` and every process below it."""
    tree = _children()
    found, stack = [], [pid]
    while stack:
        p = stack.pop()
        found.append(p)
        stack.extend(tree.get(p, []))
    return found


def label(pid: int) -> str | None:
    """What a process of the run is: ``gcs``, ``sitl`` or ``agent-<sysid>`` (None once gone)."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    words = [a.decode(errors="replace") for a in argv if a]
    if "sitl" in words:
        return "sitl"
    if "agent" in words and "--vehicle" in words:
        return "agent-" + "-".join(words[i + 1] for i, w in enumerate(words) if w == "--vehicle")
    if "run" in words:
        return "gcs"
    return None


def rss_kb(pid: int) -> int | None:
    """VmRSS of a process in kB (None once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def sample(root: int, t0: float) -> list[dict]:
    """One memory sample of every process of the run, with the host's load average."""
    load = os.getloadavg()
    rows = []
    for pid in descendants(root):
        name, rss = label(pid), rss_kb(pid)
        if name is not None and rss is not None:
            rows.append(
                {
                    "t_s": round(time.monotonic() - t0, 1),
                    "pid": pid,
                    "process": name,
                    "rss_kb": rss,
                    "load1": load[0],
                    "load5": load[1],
                    "load15": load[2],
                }
            )
    return rows


def agent_pid(root: int, sysid: int) -> int | None:
    """The ``swarm-gcs agent --vehicle sysid`` process of the run, if there is one."""
    return next((p for p in descendants(root) if label(p) == f"agent-{sysid}"), None)


def fly(
    out: Path,
    document: dict,
    faults: list[Fault],
    *,
    agents: str,
    sample_s: float,
    nice: int,
    rt_priority: int,
) -> dict:
    """Run the mission with ``swarm-gcs run`` at niceness ``nice``, or in the round-robin real-time
    scheduling class at ``rt_priority`` when it is not 0 (its SITL and agents inherit either),
    sampling memory and killing the planned agents."""
    mission_path = out / "mission.yaml"
    mission_path.write_text(yaml.safe_dump(document, sort_keys=False))
    run_dir = out / "run"
    kills = sorted((f.t_s, s) for f in faults if f.kind == "agent_kill" for s in f.vehicles)
    priority = ["chrt", "--rr", str(rt_priority)] if rt_priority else ["nice", "-n", str(nice)]
    command = [
        *priority,
        sys.executable,
        "-m",
        "gcs.cli",
        "run",
        str(mission_path),
        "--out",
        str(run_dir),
        "--agents",
        agents,
    ]
    with (out / "gcs.log").open("w") as log, (out / "rss.csv").open("w", newline="") as rss_file:
        writer = csv.DictWriter(rss_file, ["t_s", "pid", "process", "rss_kb", "load1", "load5", "load15"])
        writer.writeheader()
        t0 = time.monotonic()
        started_wall = time.time()
        process = subprocess.Popen(
            command,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        killed: list[dict] = []
        next_sample = 0.0
        while process.poll() is None:
            now = time.monotonic() - t0
            if now >= next_sample:
                writer.writerows(sample(process.pid, t0))
                rss_file.flush()
                next_sample += sample_s
            sitl_t = _sitl_time(run_dir, started_wall)
            while kills and sitl_t is not None and sitl_t >= kills[0][0]:
                at, sysid = kills.pop(0)
                pid = agent_pid(process.pid, sysid)
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                killed.append(
                    {
                        "sysid": sysid,
                        "planned_t_s": at,
                        "sitl_t_s": sitl_t,
                        "wall_unix_s": time.time(),
                        "pid": pid,
                    }
                )
            time.sleep(0.2)
        wall_s = time.monotonic() - t0
    return {
        "exit_status": process.returncode,
        "wall_s": round(wall_s, 1),
        "killed": killed,
        "started_unix_s": started_wall,
    }


def _sitl_time(run_dir: Path, started_wall: float) -> float | None:
    """The SITL's simulated time now, approximately: wall time since its world file was written
    (the SITL starts right after; in real time its clock runs with the wall clock)."""
    world = run_dir / "world.json"
    try:
        return time.time() - world.stat().st_mtime
    except OSError:
        return None


# --- the tlogs ---------------------------------------------------------------------------------


def check_tlog(path: Path) -> dict:
    """Sequence and time continuity of one tlog (module docstring).

    The frames are those pymavlink would return (``protocols.mavlink_frames.read_tlog_frames``,
    checked against pymavlink by the GCS's tlog tests): good checksums, known messages. Every byte
    of the file must belong to one of them (``unaccounted_bytes`` 0: no damaged or unknown frame).
    """
    data = path.read_bytes()
    found = read_tlog_frames(data, list(mavlink.mavlink_map))
    byte = np.frombuffer(found.data, dtype=np.uint8)
    v2 = found.header == HEADER_V2
    seq = byte[found.start + np.where(v2, 4, 2)].astype(np.int64)
    compid = byte[found.start + np.where(v2, 6, 4)].astype(np.int64)
    stamp_us = np.zeros(len(found.start), dtype=np.int64)
    for k in range(TLOG_STAMP_BYTES):  # big-endian, just before its frame
        stamp_us = stamp_us << 8 | byte[found.start - TLOG_STAMP_BYTES + k]
    lost = duplicated = 0
    gaps: list[dict] = []
    for sysid, comp in sorted(set(zip(found.src_system.tolist(), compid.tolist(), strict=True))):
        rows = np.flatnonzero((found.src_system == sysid) & (compid == comp))
        skipped = (np.diff(seq[rows]) - 1) % 256
        duplicated += int((skipped == 255).sum())
        lost += int(skipped[skipped != 255].sum())
        for at in np.flatnonzero((skipped != 0) & (skipped != 255))[:20]:
            gaps.append(
                {
                    "t_us": int(stamp_us[rows[at + 1]]),
                    "sender": f"{sysid}:{comp}",
                    "skipped": int(skipped[at]),
                }
            )
    position = np.flatnonzero(found.msg_id == LOCAL_POSITION_NED)
    boot_ms = found.fields(position, mavlink.MAVLink_local_position_ned_message)["time_boot_ms"].astype(
        np.int64
    )
    intervals = np.diff(boot_ms) / 1e3
    limit = GAP_PERIODS * STREAM_PERIOD_S
    record_gaps = np.diff(stamp_us) / 1e6
    return {
        "records": len(found.start),
        "unaccounted_bytes": len(data) - int((found.size + TLOG_STAMP_BYTES).sum()),
        "senders": sorted(
            {f"{s}:{c}" for s, c in zip(found.src_system.tolist(), compid.tolist(), strict=True)}
        ),
        "lost": lost,
        "duplicated": duplicated,
        "sequence_gaps": gaps,
        "span_s": round(float(stamp_us[-1] - stamp_us[0]) / 1e6, 3) if len(stamp_us) else 0.0,
        "max_record_interval_s": round(float(record_gaps.max()), 3) if record_gaps.size else None,
        "position_samples": len(position),
        "max_position_interval_s": round(float(intervals.max()), 3) if intervals.size else None,
        "position_gaps": int((intervals > limit + 1e-9).sum()),
        "position_backwards": int((intervals <= 0).sum()),
    }


# --- memory and faults -------------------------------------------------------------------------


def memory_figures(rows: list[dict], flight_end_s: float | None) -> dict:
    """Start, end, max and slope per hour of each process's RSS over the flight (MB)."""
    by_process: dict[str, list[tuple[float, float]]] = {}
    for row in rows:
        if flight_end_s is None or float(row["t_s"]) <= flight_end_s:
            by_process.setdefault(row["process"], []).append((float(row["t_s"]), int(row["rss_kb"]) / 1024))
    figures = {}
    for name, points in sorted(by_process.items()):
        t, mb = np.array(points).T
        steady = t >= min(t[0] + 120.0, t[-1])  # after preflight and take-off have allocated
        slope = float(np.polyfit(t[steady], mb[steady], 1)[0] * 3600) if steady.sum() > 2 else None
        figures[name] = {
            "samples": len(t),
            "start_mb": round(float(mb[0]), 1),
            "after_takeoff_mb": round(float(mb[steady][0]), 1),
            "end_mb": round(float(mb[-1]), 1),
            "max_mb": round(float(mb.max()), 1),
            "slope_mb_per_h": None if slope is None else round(slope, 2),
        }
    return figures


_NOTICED = re.compile(r"noticed at t=([0-9.]+) s")
_SINCE = re.compile(r"vehicle (\d+) (?:sent no state since t=([0-9.]+) s|left the formation)")


def fault_figures(run_dir: Path, faults: list[Fault], killed: list[dict]) -> dict:
    """Each planned loss against the logged epochs (module docstring)."""
    metrics = json.loads((run_dir / "metrics.json").read_text())
    run_info = json.loads((run_dir / "run.json").read_text())
    clocks = (metrics.get("sources") or {}).get("vehicle_clocks") or {}
    epochs = metrics["epochs"]
    losses = [e for e in epochs if e["cause"].startswith("vehicle loss")]
    rows = []
    kill_at = {k["sysid"]: (k["wall_unix_s"] * 1e6 - run_info["tlog_minus_swarm_us"]) / 1e6 for k in killed}
    planned = {s: f for f in faults for s in f.vehicles}
    previous_members = set(int(s) for team in epochs[0]["teams"].values() for s in team)
    previous_leader = epochs[0]["leaders"].get("0")
    for epoch in losses:
        members = set(int(s) for team in epoch["teams"].values() for s in team)
        lost = sorted(previous_members - members)
        noticed = _NOTICED.search(epoch["cause"])
        for sysid in lost:
            fault = planned.get(sysid)
            if fault is None:
                silence = None
            elif fault.kind == "agent_kill":
                silence = kill_at.get(sysid)
            else:
                k = fault.vehicles.index(sysid)
                boot = clocks.get(str(sysid), {}).get("boot_at_swarm_s")
                silence = None if boot is None else boot + fault.t_s + k
            if silence is not None and epoch["start_s"] < silence:
                fault = silence = None  # lost before its fault: a false loss
            rows.append(
                {
                    "sysid": sysid,
                    "fault": fault.kind if fault else "none (false loss)",
                    "silent_at_swarm_s": None if silence is None else round(silence, 3),
                    "noticed_after_s": None
                    if silence is None or not noticed
                    else round(float(noticed[1]) - silence, 3),
                    "repaired_after_s": None if silence is None else round(epoch["start_s"] - silence, 3),
                    "epoch": epoch["epoch"],
                    "leader_before": previous_leader,
                    "leader_after": epoch["leaders"].get("0"),
                    "predicted_leader_after": _predicted_leader(faults, fault),
                    "settled_after_repair_s": None
                    if epoch["converged_at_s"] is None
                    else round(epoch["converged_at_s"] - epoch["start_s"], 3),
                    "steady_peak_m": epoch["steady_peak_m"],
                    "min_separation_m": epoch["min_separation_m"],
                }
            )
        previous_members, previous_leader = members, epoch["leaders"].get("0")
    expected = {s for f in faults for s in f.vehicles}
    found_by_fault = {row["sysid"] for row in rows if row["silent_at_swarm_s"] is not None}
    return {
        "losses": rows,
        "false_losses": sorted({row["sysid"] for row in rows} - found_by_fault),
        "faults_not_found": sorted(expected - found_by_fault),
        "survivors": sorted(previous_members),
        "goal": metrics.get("goal"),
        "collisions": metrics.get("collisions"),
        "separation_min_m": (metrics.get("separation") or {}).get("min_m"),
        "disturbances": metrics.get("disturbances"),
        "duration_s": metrics.get("duration_s"),
        "agents": metrics.get("agents"),
    }


def _predicted_leader(faults: list[Fault], fault: Fault | None) -> int | None:
    """The leader the plan expected after ``fault`` (the next fault's ``leader_before``)."""
    if fault is None:
        return None
    later = [f for f in faults if f.t_s > fault.t_s]
    return later[0].leader_before if later else None


# --- main --------------------------------------------------------------------------------------


def analyse(out: Path) -> dict:
    """Every figure of a finished soak in ``out`` (the module docstring), written to soak.json."""
    plan = json.loads((out / "plan.json").read_text())
    faults = [Fault(**f) for f in plan["faults"]]
    flown = json.loads((out / "flown.json").read_text()) if (out / "flown.json").exists() else {"killed": []}
    run_dir = out / "run"
    with (out / "rss.csv").open() as f:
        rows = list(csv.DictReader(f))
    tlogs = {
        p.name: check_tlog(p)
        for p in sorted(run_dir.glob("vehicle-*.tlog"), key=lambda p: int(p.stem.split("-")[1]))
    }
    result = {
        "plan": plan,
        "flown": flown,
        "tlogs": tlogs,
        "tlog_totals": {
            "records": sum(t["records"] for t in tlogs.values()),
            "lost": sum(t["lost"] for t in tlogs.values()),
            "duplicated": sum(t["duplicated"] for t in tlogs.values()),
            "position_gaps": sum(t["position_gaps"] for t in tlogs.values()),
            "unaccounted_bytes": sum(t["unaccounted_bytes"] for t in tlogs.values()),
            "max_position_interval_s": max((t["max_position_interval_s"] or 0.0) for t in tlogs.values())
            if tlogs
            else None,
        },
        "load": {
            "load1_mean": round(float(np.mean([float(r["load1"]) for r in rows])), 2) if rows else None,
            "load1_max": max((float(r["load1"]) for r in rows), default=None),
        },
    }
    if (run_dir / "metrics.json").exists():
        result["faults"] = fault_figures(run_dir, faults, flown["killed"])
    flight_end = _touchdown_sample_s(run_dir, flown.get("started_unix_s"))
    result["memory"] = memory_figures(rows, flight_end)
    result["memory_after_flight"] = memory_figures(
        [r for r in rows if flight_end is not None and float(r["t_s"]) > flight_end], None
    )
    (out / "soak.json").write_text(json.dumps(result, indent=1))
    return result


def _touchdown_sample_s(run_dir: Path, started_unix_s: float | None) -> float | None:
    """When the flight ended, on the samples' time base: the last disarm (``duration_s`` of
    ``metrics.json``), else the ``land`` phase of ``epochs.jsonl`` plus the descent; the metrics
    computed from the logs come after it and are reported apart."""
    if started_unix_s is None or not (run_dir / "run.json").exists():
        return None
    offset_s = json.loads((run_dir / "run.json").read_text())["tlog_minus_swarm_us"] / 1e6 - started_unix_s
    if (run_dir / "metrics.json").exists():
        return json.loads((run_dir / "metrics.json").read_text())["duration_s"] + offset_s
    for line in (run_dir / "epochs.jsonl").read_text().splitlines():
        record = json.loads(line)
        if record.get("phase") == "land":
            return record["time_us"] / 1e6 + offset_s + LANDING_S
    return None


def summary(result: dict) -> str:
    """A few lines for the terminal."""
    totals = result["tlog_totals"]
    lines = [
        f"tlogs: {totals['records']} records in {len(result['tlogs'])} files, "
        f"{totals['unaccounted_bytes']} bytes outside a good frame; sequence numbers: "
        f"{totals['lost']} lost, {totals['duplicated']} duplicated; LOCAL_POSITION_NED intervals "
        f"over {GAP_PERIODS * STREAM_PERIOD_S:.2f} s: {totals['position_gaps']} "
        f"(largest {totals['max_position_interval_s']} s)"
    ]
    for title, memory in (("flight", result["memory"]), ("after landing", result["memory_after_flight"])):
        for name, m in memory.items():
            lines.append(
                f"memory ({title}) {name}: {m['start_mb']} MB first, {m['after_takeoff_mb']} after 2 min, "
                f"{m['end_mb']} last, max {m['max_mb']}, slope {m['slope_mb_per_h']} MB/h "
                f"({m['samples']} samples)"
            )
    load = result["load"]
    lines.append(f"load average (1 min): mean {load['load1_mean']}, max {load['load1_max']}")
    faults = result.get("faults")
    if not faults:
        lines.append("no metrics.json: the run did not finish its results")
        return "\n".join(lines)
    for row in faults["losses"]:
        lines.append(
            f"loss V{row['sysid']} ({row['fault']}): noticed {row['noticed_after_s']} s and repaired "
            f"{row['repaired_after_s']} s after its silence; leader {row['leader_before']} -> "
            f"{row['leader_after']} (predicted {row['predicted_leader_after']}); under 0.1 m "
            f"{row['settled_after_repair_s']} s after the repair, steady peak {row['steady_peak_m']} m"
        )
    goal = faults["goal"] or {}
    lines.append(
        f"false losses: {faults['false_losses']}; faults not found: {faults['faults_not_found']}; "
        f"survivors {faults['survivors']}; goal error {goal.get('error_m')} m (leader {goal.get('leader')}); "
        f"collisions {(faults['collisions'] or {}).get('count')}; "
        f"least separation {faults['separation_min_m']} m"
    )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=3600.0, help="flight time before landing")
    parser.add_argument("--fault-every-s", type=float, default=240.0, help="time between faults")
    parser.add_argument(
        "--agents",
        default="threads",
        choices=("threads", "processes"),
        help="agents as threads of the GCS or one process each (then agent kills)",
    )
    parser.add_argument("--sample-s", type=float, default=30.0, help="memory sampling period")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        help="run the run's processes as SCHED_RR at this priority (1..99, as root; 0: normal)",
    )
    parser.add_argument(
        "--vehicle-loss-s",
        type=float,
        help="the mission's safety.vehicle_loss_s (default: the schema's, 0.4 s)",
    )
    parser.add_argument(
        "--nice",
        type=int,
        default=0,
        help="niceness of the run's processes (negative, as root: ahead of the rest of a shared host)",
    )
    parser.add_argument("--out", type=Path, default=Path("/tmp/soak/run"))
    parser.add_argument("--analyse", type=Path, help="only analyse a finished soak directory")
    args = parser.parse_args()
    if args.analyse:
        print(summary(analyse(args.analyse)))
        return 0
    out: Path = args.out
    if out.exists() and any(out.iterdir()):
        print(f"soak: --out {out} is not empty", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    document, faults = soak_mission(
        args.duration_s, args.fault_every_s, args.agents == "processes", args.seed, args.vehicle_loss_s
    )
    (out / "plan.json").write_text(
        json.dumps(
            {"args": {k: str(v) for k, v in vars(args).items()}, "faults": [asdict(f) for f in faults]},
            indent=1,
        )
    )
    for f in faults:
        print(
            f"planned: {f.kind} at {f.t_s:.1f} s {f.vehicles} ({f.leg or '-'}, leader {f.leader_before})",
            flush=True,
        )
    flown = fly(
        out,
        document,
        faults,
        agents=args.agents,
        sample_s=args.sample_s,
        nice=args.nice,
        rt_priority=args.rt_priority,
    )
    (out / "flown.json").write_text(json.dumps(flown, indent=1))
    print(f"swarm-gcs run exited {flown['exit_status']} after {flown['wall_s']} s", flush=True)
    print(summary(analyse(out)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
