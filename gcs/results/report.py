"""A run directory's results: ``metrics.json`` and the figures, recomputed from its logs alone.

A run directory holds what the supervisor wrote during the mission:

* ``vehicle-<sysid>.tlog``: every message received from each vehicle (see :mod:`gcs.results.logs`);
* ``mission.yaml``: a copy of the mission file (goal, obstacles, margins, gusts, formation rules);
* ``run.json`` (written at the start): which clock the times are on, where mission-frame positions
  come from, whether energy can be computed (:mod:`gcs.results.run_info`; without it, the built-in
  SITL in lockstep). The vehicles' telemetry is placed on the run's clock and in the mission frame
  accordingly before anything is computed (:mod:`gcs.results.placement`);
* ``outcomes.json`` (written at the end): how each agent's flight ended;
* ``epochs.jsonl``: the epoch and phase timeline, one JSON object per line, in time order:

  - a formation epoch: ``{"time_us": int, "epoch": int, "formation": str, "offsets_enu_m":
    {"<sysid>": [x, y, z]}, "team_of": {"<sysid>": team}, "leader_of_team": {"<team>": sysid},
    "cause": str}`` (``time_us`` is the simulated time it takes effect, the codec's
    ``switch_t_us``; optional ``"offsets_track": {"t_s": [...], "offsets_enu_m": {"<sysid>":
    [[x, y, z], ...]}}`` gives slots that move once the epoch has formed (a team riding its
    leader's path or following it in single file), interpolated in time; any further keys are
    ignored);
  - a phase: ``{"time_us": int, "phase": str}``: ``takeoff``, ``cruise`` (the climb is over and
    the formation flies its path), ``hold`` (an unmapped obstacle blocked the flight: the swarm
    stopped where it was) and ``land`` are used, other names are ignored. The first ``land``
    phase ends the judged flight: formation metrics and the goal error stop there.

``metrics.json`` (schema 1; keys sorted, floats rounded to 6 decimals, ``null`` for what is
undefined, no wall-clock values, so the same logs always give the same bytes). Times in seconds of
the run's clock (``sources.clock``: the vehicles' shared clock, or the GCS's swarm clock, the clock
of ``epochs.jsonl``), positions in the mission frame (ENU metres about the mission origin),
distances in metres, energy in newton-seconds:

* ``schema``: 1; ``vehicles``: system ids; ``duration_s``: when the last vehicle was seen
  disarmed after its flight (its first disarmed HEARTBEAT after the last armed one), or the last
  logged time when a vehicle never disarmed (how long a log runs on after that depends on when
  its agent stopped reading, which a loaded machine changes);
  ``liftoff_s``: first time a vehicle is 0.2 m above its height at the ``takeoff`` phase (its first
  logged height without one);
  ``flight_end_s``: start of the ``land`` phase, or the last logged time; ``hold_s``: start of
  the ``hold`` phase (null when the swarm never held).
* ``formation``: ``threshold_m`` (0.1) and ``hold_s`` (2): an epoch has settled (converged) at the
  first time from which its largest follower error stays below the threshold for ``hold_s``
  (:func:`gcs.core.metrics.convergence`; a later excursion shows in the peaks, not here);
  ``converged`` (every epoch settled); ``convergence_after_liftoff_s`` (the first epoch's settling,
  searched from ``liftoff_s`` on, minus ``liftoff_s``: never negative);
  ``steady_state_rms_m``, ``steady_state_rms_axis_m`` [x, y, z] and ``steady_state_peak_m`` pooled
  over the steady part of every epoch that settled (of every epoch, each from its second half,
  when none did); ``peak_m`` the re-formed peak: the largest follower error over the same parts,
  each epoch from its own settling, so the step to new slots at a switch is not in it, with
  ``peak_t_s``, ``peak_sysid`` and ``peak_epoch``; and ``cruise_peak_m`` the largest from the
  ``cruise`` phase (the end of the climb) to landing, switches included (null without a
  ``cruise`` phase record).
* ``epochs``: per epoch ``epoch``, ``formation``, ``cause``, ``start_s``, ``end_s``, ``teams``
  {team: [sysids]}, ``leaders`` {team: sysid}, ``converged_at_s``, ``convergence_time_s``,
  ``steady_from_s`` (its settling, or the middle of the epoch when it never settled),
  ``steady_rms_m``, ``steady_rms_axis_m``, ``steady_peak_m`` (from ``steady_from_s`` to its end,
  so reported whether or not it settled), ``steady_peak_t_s`` and ``steady_peak_sysid`` (when and
  whose), ``min_separation_m`` (closest approach of any two vehicles during the epoch, its
  transition included), ``slots_reassigned``: for an epoch flying one of the mission's formations,
  {vehicle name: name of the vehicle whose slot of the file it flies} (``{}`` when every vehicle
  holds its own; a switch back assigns slots without crossings, not by name), null otherwise.
* ``switches``: every epoch after the first: ``t_s``, ``epoch``, ``from``, ``to`` (formation
  names), ``teams`` (count after), ``cause``, ``duration_s`` (its convergence time, null if the
  new formation never settled).
* ``disturbances``: per wind gust of the mission (gusts that overlap or touch are one
  disturbance, from the first start to the last end): ``start_s``, ``end_s``, ``peak_m``,
  ``peak_t_s``, ``peak_axis_m``, ``recovery_time_s`` (searched until the next formation switch or
  the end of the flight, whichever is first; null if not recovered by then) and
  ``leader_path_deviation_m``, the leader's largest distance from its path over the same span
  (null when ``leader_path`` is).
* ``separation``: ``min_m``, ``t_s``, ``pair`` [sysid, sysid], ``required_m`` (mission minimum),
  ``below_minimum``: every stretch over which a pair was closer than ``required_m``, [{``pair``,
  ``from_s``, ``to_s``, ``min_m``, ``t_s``}] in time order (``[]`` when the minimum was kept).
* ``obstacles``: null without obstacles, else ``min_clearance_m`` (signed, vehicle centre to the
  obstacle's surface, in 3-D: an obstacle with a height is a prism), ``t_s``, ``sysid``,
  ``obstacle`` (index in the mission's ``obstacles`` followed by its ``unmapped_obstacles``),
  ``margin_m``, ``below_margin``: every stretch over which a vehicle was nearer an obstacle than
  ``margin_m``, [{``sysid``, ``obstacle``, ``from_s``, ``to_s``, ``min_m``, ``t_s``}] in time order.
* ``collisions``: ``count`` and ``events`` [{``t_s``, ``sysid``, ``severity``, ``text``}]: the
  vehicles' STATUSTEXT reports of a crash or collision (the word "crash", "collision" or
  "collided"; "crashed: ..." refusals of commands are not new collisions), and ArduPilot SITL's
  "SIM Hit ground at X m/s" when X exceeds the mission's ``safety.max_touchdown_speed_mps``
  (:mod:`gcs.results.collisions`).
* ``goal``: null without a goal, else ``target_enu_m``, ``leader`` (leader of the lowest team in
  the last epoch), ``at_s`` (``flight_end_s``), ``error_m``, ``horizontal_error_m``,
  ``min_error_m`` (closest the leader came).
* ``leader_path``: null when the run switched formation or the mission gives no path (the planner
  re-plans then), else ``leader`` and ``max_deviation_m``: the largest distance of the first
  leader from the mission's path (start, top of climb, waypoints) between lift-off and landing.
* ``energy``: ``per_vehicle_n_s`` {sysid: ∫ u1 dt}, ``total_n_s``, ``max_thrust_n`` {sysid: the
  T_max used, from the vehicle's VEH_THR_MAX_N parameter in the log, else the mission's}; null when
  ``run.json`` gives no PWM-to-thrust mapping (``"energy": null``, e.g. ArduPilot's PWM), with the
  reason in ``unavailable``.
* ``unavailable``: {metric: reason} for every metric left null for the whole run because the logs
  cannot give it (today only ``energy``); ``{}`` when every metric could be computed.
* ``sources``: what the metrics were computed on, from ``run.json``: ``clock`` (``vehicle`` |
  ``gcs``), ``positions`` (``local``: LOCAL_POSITION_NED | ``global``: GLOBAL_POSITION_INT through
  the mission origin), ``energy`` (``rotor_pwm`` | null), ``autopilots`` {sysid: kind}, and
  ``vehicle_clocks``: null on a shared clock, else {sysid: {``boot_at_swarm_s`` (the swarm time
  at which the vehicle's clock read 0, its fixed link latency included), ``drift_ppm`` (its
  clock's rate against the swarm clock's; resolved only once the log is long enough for the drift
  to exceed the stamps' millisecond)}} from :mod:`gcs.results.clock_fit` (a vehicle whose log has
  no timed sample is left out).
* ``agents``: ``outcomes.json`` as it is, {sysid: {``status``, ``reason``, ``landed``}}, so that
  every agent's failure and its reason is in the metrics; null when the run left no
  ``outcomes.json``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from gcs.core import metrics
from gcs.results.clock_fit import ClockMap
from gcs.results.collisions import is_collision
from gcs.results.files import write_text_atomic
from gcs.results.logs import TLOG_SUFFIX, sysid_of_tlog
from gcs.results.placement import common_grid_s, placed
from gcs.results.run_info import BUILTIN_LOCKSTEP, AgentResult, RunInfo, read_outcomes, read_run_info
from gcs.results.telemetry import VehicleTelemetry, read_tlog
from protocols.errors import UserError
from protocols.mavlink_profile import PARAM_MAX_THRUST_N
from protocols.mission import Mission, load_mission
from protocols.world import Obstacle

METRICS_FILENAME = "metrics.json"
EPOCHS_FILENAME = "epochs.jsonl"
MISSION_FILENAME = "mission.yaml"
SCHEMA_VERSION = 1
TAKEOFF_PHASE = "takeoff"
LAND_PHASE = "land"
HOLD_PHASE = "hold"
CRUISE_PHASE = "cruise"
LIFTOFF_HEIGHT_M = 0.2
_DECIMALS = 6
DEFAULT_MAX_TOUCHDOWN_SPEED_MPS = 1.5  # the mission schema's default, for runs without a mission copy

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class RunSpec:
    """What the metrics need of the mission (all optional: a bare log still gets its metrics).

    Attributes:
        goal_enu_m: the leader's goal, ENU metres.
        obstacles: the mission's obstacles (protocols.world models), mapped then unmapped.
        unmapped_from: the index in ``obstacles`` where the unmapped ones begin (figures mark them).
        obstacle_margin_m: the configured safety margin around obstacles.
        min_separation_m: the configured minimum vehicle–vehicle distance.
        disturbances_s: ``(start_s, end_s)`` of each wind gust, on the built-in SITL's clock (from its
            start; :meth:`Run.disturbances_s` places them on the run's clock).
        rotate_with_heading: formation offsets rotate with the leader's yaw.
        max_thrust_n: maximum collective thrust of each vehicle by system id (None: unknown), used
            when its log lacks the VEH_THR_MAX_N parameter.
        leader_path_enu_m: the first leader's planned path: its start, the top of the climb, then
            the mission's waypoints (ENU metres).
        max_touchdown_speed_mps: an autopilot's "SIM Hit ground at X m/s" faster than this is a
            collision (:mod:`gcs.results.collisions`).
        names: each vehicle's name by system id (slot reassignments are listed by name).
        formations: the mission's formations: offsets (formation frame, metres) by system id, by
            name, so that an epoch flying one of them can say who holds whose slot.
    """

    goal_enu_m: Vec3 | None = None
    obstacles: tuple[Obstacle, ...] = ()
    unmapped_from: int | None = None
    obstacle_margin_m: float | None = None
    min_separation_m: float | None = None
    disturbances_s: tuple[tuple[float, float], ...] = ()
    rotate_with_heading: bool = False
    max_thrust_n: Mapping[int, float | None] = field(default_factory=dict)
    leader_path_enu_m: tuple[Vec3, ...] = ()
    max_touchdown_speed_mps: float = DEFAULT_MAX_TOUCHDOWN_SPEED_MPS
    names: Mapping[int, str] = field(default_factory=dict)
    formations: Mapping[str, Mapping[int, Vec3]] = field(default_factory=dict)


@dataclass(frozen=True)
class Run:
    """Everything read back from a run directory.

    Attributes:
        directory: the run directory.
        vehicles: each vehicle's telemetry on the run's clock and in the mission frame
            (:func:`gcs.results.placement.placed`).
        epochs: the formation epochs, in time order.
        phases: ``(t_s, name)`` of the phase records, in time order.
        spec: what the metrics need of the mission.
        info: the run's ``run.json`` (:data:`gcs.results.run_info.BUILTIN_LOCKSTEP` without one).
        clocks: the map of each vehicle's clock onto the swarm clock (``clock="gcs"`` only).
        agents: how each agent ended (``outcomes.json``), None without the file.
    """

    directory: Path
    vehicles: Mapping[int, VehicleTelemetry]
    epochs: tuple[metrics.Epoch, ...]
    phases: tuple[tuple[float, str], ...]
    spec: RunSpec
    info: RunInfo = BUILTIN_LOCKSTEP
    clocks: Mapping[int, ClockMap] = field(default_factory=dict)
    agents: Mapping[int, AgentResult] | None = None

    @property
    def sysids(self) -> tuple[int, ...]:
        """Vehicle system ids, ascending."""
        return tuple(sorted(self.vehicles))

    def track(self) -> metrics.SwarmTrack:
        """Every vehicle's position and yaw on one grid (:func:`gcs.results.placement.common_grid_s`)."""
        ids = self.sysids
        telemetry = [self.vehicles[s] for s in ids]
        grid = common_grid_s([v.t_s for v in telemetry], shared_clock=self.info.clock == "vehicle")
        return metrics.interpolate_track(
            grid,
            ids,
            times_s=[v.t_s for v in telemetry],
            positions_enu_m=[v.pos_enu_m for v in telemetry],
            yaw_times_s=[v.att_t_s for v in telemetry],
            yaws_rad=[v.euler_rad[:, 2] for v in telemetry],
        )

    def disturbances_s(self) -> tuple[tuple[float, float], ...]:
        """The gust windows on the run's clock.

        A mission's gusts are times of the built-in SITL's clock, which blows them from its start.
        In lockstep that clock is the swarm clock; in real time the swarm clock has its own zero,
        so a window is placed by the SITL's vehicles' fitted clocks (one clock for all of them: the
        median of their maps, which a vehicle silenced early cannot skew).
        """
        maps = [c for s, c in self.clocks.items() if self.info.autopilots.get(s) == "builtin_sitl"]
        if not maps:
            return self.spec.disturbances_s

        def placed_s(t_s: float) -> float:
            return float(np.median([m.swarm_us(t_s * 1e6) for m in maps])) / 1e6

        return tuple((placed_s(start), placed_s(end)) for start, end in self.spec.disturbances_s)

    def phase_start_s(self, name: str) -> float | None:
        """When the first phase record called ``name`` starts, or None."""
        return min((t for t, phase in self.phases if phase == name), default=None)

    def flight_end_s(self, track: metrics.SwarmTrack) -> float:
        """Start of the landing phase, or the last logged time."""
        land = self.phase_start_s(LAND_PHASE)
        last = float(track.t_s[-1]) if track.t_s.size else 0.0
        return land if land is not None else last


def _ints(mapping: Mapping[str, object]) -> dict[int, int]:
    return {int(k): int(v) for k, v in mapping.items()}


def _offsets(mapping: Mapping[str, Sequence[float]]) -> dict[int, Vec3]:
    return {int(k): (float(v[0]), float(v[1]), float(v[2])) for k, v in mapping.items()}


def _offsets_track(record: Mapping | None) -> tuple[np.ndarray, dict[int, np.ndarray]] | None:
    if record is None:
        return None
    times = np.asarray(record["t_s"], dtype=float)
    offsets = {
        int(k): np.asarray(v, dtype=float).reshape(len(times), 3) for k, v in record["offsets_enu_m"].items()
    }
    return times, offsets


def read_timeline(path: Path) -> tuple[tuple[metrics.Epoch, ...], tuple[tuple[float, str], ...]]:
    """Parse ``epochs.jsonl`` into epochs and phases, each sorted by time (see the module docstring).

    Raises:
        UserError: a line is not JSON or an epoch record lacks a field, naming the file and line.
    """
    epochs: list[metrics.Epoch] = []
    phases: list[tuple[float, str]] = []
    if not path.is_file():
        return (), ()
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
            t_s = int(record["time_us"]) / 1e6
            if "epoch" in record:
                epochs.append(
                    metrics.Epoch(
                        t_s=t_s,
                        epoch=int(record["epoch"]),
                        formation=str(record["formation"]),
                        offsets_enu_m=_offsets(record["offsets_enu_m"]),
                        team_of=_ints(record["team_of"]),
                        leader_of_team=_ints(record["leader_of_team"]),
                        cause=str(record.get("cause", "")),
                        offsets_track=_offsets_track(record.get("offsets_track")),
                        settled_s=None if "settled_us" not in record else int(record["settled_us"]) / 1e6,
                    )
                )
            elif "phase" in record:
                phases.append((t_s, str(record["phase"])))
        except (ValueError, KeyError, TypeError, AttributeError) as error:
            raise UserError(f"{path}, line {number}: not a valid epoch or phase record ({error}).") from None
    epochs.sort(key=lambda e: (e.t_s, e.epoch))
    phases.sort(key=lambda p: p[0])
    return tuple(epochs), tuple(phases)


def load_run(run_dir: str | Path, spec: RunSpec | None = None) -> Run:
    """Read a run directory's tlogs, timeline, ``run.json`` and ``outcomes.json``; ``spec`` defaults to
    the one of its mission copy.

    Raises:
        UserError: the directory is missing or holds no vehicle tlog, or a file in it is malformed.
    """
    directory = Path(run_dir)
    if not directory.is_dir():
        raise UserError(f"{directory}: no such run directory.")
    logs = sorted(p for p in directory.glob(f"*{TLOG_SUFFIX}") if sysid_of_tlog(p) is not None)
    if not logs:
        raise UserError(f"{directory}: no vehicle-<sysid>{TLOG_SUFFIX} telemetry logs in this directory.")
    info = read_run_info(directory)
    vehicles: dict[int, VehicleTelemetry] = {}
    clocks: dict[int, ClockMap] = {}
    for path in logs:
        telemetry, clock = placed(read_tlog(path), info, path)
        vehicles[telemetry.sysid] = telemetry
        if clock is not None:
            clocks[telemetry.sysid] = clock
    epochs, phases = read_timeline(directory / EPOCHS_FILENAME)
    if spec is None:
        spec = spec_from_mission_file(directory / MISSION_FILENAME)
    return Run(directory, vehicles, epochs, phases, spec, info, clocks, read_outcomes(directory))


def spec_from_mission_file(path: Path) -> RunSpec:
    """The metrics' view of a mission file; an empty spec when the run has no mission copy."""
    if not path.is_file():
        return RunSpec()
    return spec_from_mission(load_mission(path))


def _leader_path(mission: Mission) -> tuple[Vec3, ...]:
    start = mission.vehicle(mission.leader_ids()[0]).initial_position_m
    climb = mission.reference.climb_altitude_m
    points = [tuple(start)] + ([(start[0], start[1], climb)] if climb is not None else [])
    return tuple((float(p[0]), float(p[1]), float(p[2])) for p in points + mission.reference.points_m())


def spec_from_mission(mission: Mission) -> RunSpec:
    """The metrics' view of a validated mission: goal, obstacles, margins, gust windows, rules."""
    return RunSpec(
        leader_path_enu_m=_leader_path(mission),
        goal_enu_m=tuple(mission.reference.points_m()[-1]),
        obstacles=(*mission.obstacles, *mission.unmapped_obstacles),
        unmapped_from=len(mission.obstacles),
        obstacle_margin_m=mission.safety.obstacle_margin_m,
        min_separation_m=mission.safety.min_separation_m,
        disturbances_s=metrics.merged_windows([(g.start_s, g.end_s) for g in mission.wind.gusts]),
        rotate_with_heading=mission.rotate_with_heading,
        max_thrust_n={s: mission.model_of(s).max_thrust_n for s in mission.system_ids()},
        max_touchdown_speed_mps=mission.safety.max_touchdown_speed_mps,
        names={v.system_id: v.name for v in mission.vehicles},
        formations={
            name: {
                sysid: tuple(float(c) for c in offset)
                for sysid, offset in mission.formation_offsets(name).items()
            }
            for name in mission.formations
        },
    )


def _liftoff_s(run: Run) -> float | None:
    """First time a vehicle is :data:`LIFTOFF_HEIGHT_M` above where it stood at the take-off.

    Heights are judged from the ``takeoff`` phase on (from the first sample without one): a real
    autopilot's altitude estimate wanders by tenths of a metre while its EKF settles on the
    ground before the flight, which is no lift-off.
    """
    takeoff_s = run.phase_start_s(TAKEOFF_PHASE)
    times = []
    for v in run.vehicles.values():
        first = 0 if takeoff_s is None else int(np.searchsorted(v.t_s, takeoff_s))
        if first < v.t_s.size:
            z = v.pos_enu_m[first:, 2]
            up = np.flatnonzero(z > z[0] + LIFTOFF_HEIGHT_M)
            if up.size:
                times.append(float(v.t_s[first + up[0]]))
    return min(times) if times else None


def _epoch_entries(
    run: Run, errors: metrics.FormationErrors, flight_end_s: float, liftoff_s: float | None
) -> list[tuple[metrics.Epoch, float, metrics.Convergence]]:
    """Each epoch with its end and how it settled; the first is searched from the lift-off on, so
    that vehicles standing on their slots before it do not count as a formed formation (that gave
    a convergence "-1.12 s after lift-off")."""
    entries = []
    for k, epoch in enumerate(run.epochs):
        end = run.epochs[k + 1].t_s if k + 1 < len(run.epochs) else flight_end_s
        end = min(end, flight_end_s)
        search_from = liftoff_s if k == 0 else None
        entries.append(
            (
                epoch,
                end,
                metrics.convergence(
                    errors, epoch.t_s, end, search_from_s=search_from, settled_s=epoch.settled_s
                ),
            )
        )
    return entries


def _reformed(
    entries: list[tuple[metrics.Epoch, float, metrics.Convergence]],
) -> list[tuple[metrics.Epoch, float, metrics.Convergence]]:
    """The epochs whose steady figures describe a formed formation: those that converged, or every
    epoch when none did (then their second halves, :func:`gcs.core.metrics.steady_window`)."""
    converged = [entry for entry in entries if entry[2].converged_at_s is not None]
    return converged or entries


def _reformed_peak(
    errors: metrics.FormationErrors, entries: list[tuple[metrics.Epoch, float, metrics.Convergence]]
) -> tuple[metrics.Worst | None, int | None]:
    """The largest follower error once formed, over every epoch from its own convergence (the step
    to new slots at a switch is no error of a formed formation: it put 3.5-22 m into ``peak_m``),
    and the epoch it happened in."""
    worst: tuple[metrics.Worst | None, int | None] = (None, None)
    for epoch, end, c in _reformed(entries):
        found = metrics.worst_between(
            errors, *metrics.steady_window(epoch.t_s, end, c.converged_at_s, epoch.settled_s)
        )
        if found is not None and (worst[0] is None or found.error_m > worst[0].error_m):
            worst = (found, epoch.epoch)
    return worst


def _reassigned(run: Run, epoch: metrics.Epoch) -> dict[str, str] | None:
    """Who flies whose slot, by vehicle name, when the epoch flies one of the mission's formations
    and a vehicle holds another's slot there (a switch back assigns slots without crossings, not
    by name); None for the planner's own formations or without a mission copy."""
    slots = run.spec.formations.get(epoch.formation)
    if slots is None or len(epoch.leader_of_team) != 1:
        return None
    names = run.spec.names
    moved = {}
    for sysid, offset in sorted(epoch.offsets_enu_m.items()):
        owner = min(slots, key=lambda s: float(np.linalg.norm(np.subtract(slots[s], offset))))
        if owner != sysid and np.linalg.norm(np.subtract(slots[owner], offset)) < 1e-3:
            moved[names.get(sysid, str(sysid))] = names.get(owner, str(owner))
    return moved


def _breach_entries(breaches: Sequence[metrics.Breach], what: str) -> list[dict[str, object]]:
    """Breaches for metrics.json: ``pair`` (separation) or ``sysid`` and ``obstacle`` (clearance)."""
    entries = []
    for b in breaches:
        who: dict[str, object] = (
            {"pair": [b.a, b.b]} if what == "separation" else {"sysid": b.a, "obstacle": b.b}
        )
        entries.append({**who, "from_s": b.start_s, "to_s": b.end_s, "min_m": b.least_m, "t_s": b.t_s})
    return entries


def _teams(epoch: metrics.Epoch) -> dict[int, list[int]]:
    teams: dict[int, list[int]] = {}
    for sysid, team in sorted(epoch.team_of.items()):
        teams.setdefault(team, []).append(sysid)
    return teams


def _segment_end(run: Run, t_s: float, flight_end_s: float) -> float:
    """End of the formation segment containing ``t_s``: the next switch, or the end of the flight."""
    later = [e.t_s for e in run.epochs if e.t_s > t_s]
    return min([flight_end_s, *later])


def _leader_deviation(run: Run, track: metrics.SwarmTrack) -> metrics.FloatArray | None:
    """Cross-track error of the first leader from the mission path, while no switch re-planned it."""
    if not run.spec.leader_path_enu_m or len(run.epochs) != 1:
        return None
    leader = run.epochs[0].leader_of_team[min(run.epochs[0].leader_of_team)]
    return metrics.path_deviation_m(
        track.pos_enu_m[track.row(leader)], np.asarray(run.spec.leader_path_enu_m)
    )


def _disturbances(
    run: Run, errors: metrics.FormationErrors, deviation: metrics.FloatArray | None, flight_end_s: float
) -> list[dict[str, object]]:
    entries = []
    for start, end in run.disturbances_s():
        window_end = _segment_end(run, end, flight_end_s)
        response = metrics.disturbance_response(errors, start, end, window_end)
        until = window_end if response.recovery_time_s is None else end + response.recovery_time_s
        entries.append(
            {
                **asdict(response),
                "leader_path_deviation_m": None
                if deviation is None
                else metrics.max_between(errors.t_s, deviation, start, until),
            }
        )
    return entries


def _distance(closest: metrics.Closest | None) -> float | None:
    return None if closest is None else closest.distance_m


def _worst_from(errors: metrics.FormationErrors, start_s: float | None, end_s: float) -> float | None:
    return None if start_s is None else metrics.max_between(errors.t_s, errors.worst_m(), start_s, end_s)


def _steady_fields(prefix: str, steady: metrics.SteadyState | None) -> dict[str, object]:
    return {
        f"{prefix}rms_m": None if steady is None else steady.rms_m,
        f"{prefix}rms_axis_m": None if steady is None else steady.rms_axis_m,
        f"{prefix}peak_m": None if steady is None else steady.peak_m,
    }


def _steady_peak(
    errors: metrics.FormationErrors, epoch: metrics.Epoch, end_s: float, c: metrics.Convergence
) -> dict[str, object]:
    """Where an epoch's steady figures start, and when and whose its steady peak was."""
    start, stop = metrics.steady_window(epoch.t_s, end_s, c.converged_at_s, epoch.settled_s)
    worst = metrics.worst_between(errors, start, stop)
    return {
        "steady_from_s": start,
        "steady_peak_t_s": None if worst is None else worst.t_s,
        "steady_peak_sysid": None if worst is None else worst.sysid,
    }


def _goal(run: Run, track: metrics.SwarmTrack, flight_end_s: float) -> dict[str, object] | None:
    if run.spec.goal_enu_m is None:
        return None
    # The swarm leader of the last epoch that has one (a loss epoch that leaves no team has none).
    leaders = next((e.leader_of_team for e in reversed(run.epochs) if e.leader_of_team), None)
    leader = leaders[min(leaders)] if leaders else track.sysids[0]
    target = np.asarray(run.spec.goal_enu_m, dtype=float)
    at = metrics.position_at(track, leader, flight_end_s)
    path = track.pos_enu_m[track.row(leader)]
    distances = np.linalg.norm(path - target, axis=-1)
    return {
        "target_enu_m": target.tolist(),
        "leader": leader,
        "at_s": flight_end_s,
        "error_m": None if at is None else float(np.linalg.norm(at - target)),
        "horizontal_error_m": None if at is None else float(np.linalg.norm(at[:2] - target[:2])),
        "min_error_m": float(np.nanmin(distances)) if np.isfinite(distances).any() else None,
    }


def _energy(run: Run) -> dict[str, object] | None:
    if run.info.energy is None:
        return None
    per_vehicle: dict[int, float | None] = {}
    max_thrust: dict[int, float | None] = {}
    for sysid, v in sorted(run.vehicles.items()):
        t_max = v.params.get(PARAM_MAX_THRUST_N, run.spec.max_thrust_n.get(sysid))
        max_thrust[sysid] = t_max
        per_vehicle[sysid] = (
            None if t_max is None else metrics.thrust_impulse_n_s(v.motor_t_s, v.motor_fraction, t_max)
        )
    known = [e for e in per_vehicle.values() if e is not None]
    total = sum(known) if len(known) == len(per_vehicle) else None
    return {"per_vehicle_n_s": per_vehicle, "total_n_s": total, "max_thrust_n": max_thrust}


def compute_metrics(run: Run) -> dict[str, object]:
    """The metrics of a run as a JSON-ready dict (schema in the module docstring)."""
    track = run.track()
    flight_end = run.flight_end_s(track)
    errors = metrics.formation_errors(track, run.epochs, run.spec.rotate_with_heading)
    liftoff = _liftoff_s(run)
    entries = _epoch_entries(run, errors, flight_end, liftoff)
    first = entries[0][2] if entries else None
    steady_windows = [
        metrics.steady_window(e.t_s, end, c.converged_at_s, e.settled_s) for e, end, c in _reformed(entries)
    ]
    peak, peak_epoch = _reformed_peak(errors, entries)
    formation = {
        "threshold_m": metrics.CONVERGENCE_THRESHOLD_M,
        "hold_s": metrics.CONVERGENCE_HOLD_S,
        "converged": bool(entries) and all(c.converged_at_s is not None for _, _, c in entries),
        "convergence_after_liftoff_s": (
            first.converged_at_s - liftoff
            if first is not None and first.converged_at_s is not None and liftoff is not None
            else None
        ),
        "peak_m": None if peak is None else peak.error_m,
        "peak_t_s": None if peak is None else peak.t_s,
        "peak_sysid": None if peak is None else peak.sysid,
        "peak_epoch": peak_epoch,
        "cruise_peak_m": _worst_from(errors, run.phase_start_s(CRUISE_PHASE), flight_end),
        **_steady_fields("steady_state_", metrics.steady_state(errors, steady_windows)),
    }
    epochs = [
        {
            "epoch": e.epoch,
            "formation": e.formation,
            "cause": e.cause,
            "start_s": e.t_s,
            "end_s": end,
            "settled_s": e.settled_s,
            "teams": _teams(e),
            "leaders": dict(e.leader_of_team),
            "converged_at_s": c.converged_at_s,
            "convergence_time_s": c.convergence_time_s,
            **_steady_fields("steady_", c.steady),
            **_steady_peak(errors, e, end, c),
            "min_separation_m": _distance(metrics.min_vehicle_distance(track.between(e.t_s, end))),
            "slots_reassigned": _reassigned(run, e),
        }
        for e, end, c in entries
    ]
    switches = [
        {
            "t_s": e.t_s,
            "epoch": e.epoch,
            "from": entries[k - 1][0].formation,
            "to": e.formation,
            "teams": len(e.leader_of_team),
            "cause": e.cause,
            "duration_s": c.convergence_time_s,
        }
        for k, (e, _, c) in enumerate(entries)
        if k > 0
    ]
    deviation = _leader_deviation(run, track)
    disturbances = _disturbances(run, errors, deviation, flight_end)
    # Judged from the first epoch on: before it the vehicles sit still where they started, so their
    # distances tie and the argmin would be the first logged instant, which depends on when each
    # agent happened to connect rather than on the flight.
    flown = track.between(run.epochs[0].t_s, np.inf) if run.epochs else track
    closest = metrics.min_vehicle_distance(flown)
    clearance = metrics.min_obstacle_clearance(flown, run.spec.obstacles) if run.spec.obstacles else None
    too_close = (
        []
        if run.spec.min_separation_m is None
        else metrics.separation_breaches(flown, run.spec.min_separation_m)
    )
    too_near = (
        []
        if run.spec.obstacle_margin_m is None or not run.spec.obstacles
        else metrics.clearance_breaches(flown, run.spec.obstacles, run.spec.obstacle_margin_m)
    )
    collisions = [
        {"t_s": e.t_s, "sysid": sysid, "severity": e.severity, "text": e.text}
        for sysid, v in sorted(run.vehicles.items())
        for e in v.events
        if is_collision(e.text, run.spec.max_touchdown_speed_mps)
    ]
    return {
        "schema": SCHEMA_VERSION,
        "vehicles": list(run.sysids),
        "duration_s": _duration_s(run, track),
        "liftoff_s": liftoff,
        "flight_end_s": flight_end,
        "hold_s": run.phase_start_s(HOLD_PHASE),
        "formation": formation,
        "epochs": epochs,
        "switches": switches,
        "disturbances": disturbances,
        "separation": {
            "min_m": None if closest is None else closest.distance_m,
            "t_s": None if closest is None else closest.t_s,
            "pair": None if closest is None else [closest.a, closest.b],
            "required_m": run.spec.min_separation_m,
            "below_minimum": _breach_entries(too_close, "separation"),
        },
        "obstacles": None
        if clearance is None
        else {
            "min_clearance_m": clearance.distance_m,
            "t_s": clearance.t_s,
            "sysid": clearance.a,
            "obstacle": clearance.b,
            "margin_m": run.spec.obstacle_margin_m,
            "below_margin": _breach_entries(too_near, "clearance"),
        },
        "collisions": {"count": len(collisions), "events": collisions},
        "goal": _goal(run, track, flight_end),
        "leader_path": None
        if deviation is None
        else {
            "leader": run.epochs[0].leader_of_team[min(run.epochs[0].leader_of_team)],
            "max_deviation_m": metrics.max_between(track.t_s, deviation, liftoff or 0.0, flight_end),
        },
        "energy": _energy(run),
        "unavailable": _unavailable(run),
        "sources": _sources(run),
        "agents": None if run.agents is None else {s: asdict(a) for s, a in run.agents.items()},
    }


def _unavailable(run: Run) -> dict[str, str]:
    """Why a metric is null for the whole run, by metric name (see the module docstring)."""
    reasons = {}
    if run.info.energy is None:
        kinds = sorted(set(run.info.autopilots.values())) or ["unknown"]
        reasons["energy"] = (
            f"run.json gives no PWM-to-thrust mapping for these autopilots ({', '.join(kinds)}): "
            "SERVO_OUTPUT_RAW does not tell their rotor thrust"
        )
    return reasons


def _sources(run: Run) -> dict[str, object]:
    """Which clock, frame and energy mapping the metrics were computed on, and each vehicle's clock map."""
    return {
        "clock": run.info.clock,
        "positions": run.info.positions,
        "energy": run.info.energy,
        "autopilots": dict(sorted(run.info.autopilots.items())),
        "vehicle_clocks": None
        if run.info.clock == "vehicle"
        else {
            sysid: {
                "boot_at_swarm_s": clock.swarm_us(0.0) / 1e6,
                "drift_ppm": clock.drift * 1e6,
            }
            for sysid, clock in sorted(run.clocks.items())
        },
    }


def _duration_s(run: Run, track: metrics.SwarmTrack) -> float | None:
    """See ``duration_s`` in the module docstring."""
    disarmed = []
    for v in run.vehicles.values():
        armed = np.flatnonzero(v.armed)
        if armed.size == 0 or armed[-1] + 1 >= v.armed.size:
            return float(track.t_s[-1]) if track.t_s.size else None
        disarmed.append(float(v.status_t_s[armed[-1] + 1]))
    return max(disarmed, default=None)


def _canonical(value: object) -> object:
    """Rounded floats, string keys, lists for tuples and arrays; NaN and infinity become null."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_canonical(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return round(number, _DECIMALS) + 0.0 if math.isfinite(number) else None
    return value


def metrics_json(values: Mapping[str, object]) -> str:
    """The canonical text of ``metrics.json``: sorted keys, rounded floats, two-space indent."""
    return json.dumps(_canonical(values), sort_keys=True, indent=2, allow_nan=False) + "\n"


def write_metrics(run: Run) -> Path:
    """Compute the run's metrics and write ``metrics.json`` into its directory, whole or not at all.

    Raises:
        gcs.results.files.ResultWriteError: the directory or the disk refused the file.
    """
    return write_text_atomic(run.directory / METRICS_FILENAME, metrics_json(compute_metrics(run)))
