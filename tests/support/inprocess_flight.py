"""Fly a whole mission in process, without sockets, and judge it as ``swarm-gcs run`` does.

The adapter between a :class:`protocols.mission.Mission` and the in-process way of flying of
``tests/unit/gcs/swarm_harness.py`` (the SITL's ``Fleet`` stepped in 20 ms lockstep with the GCS
control step), for the generated-mission property test and survey. What the agents do is taken
from the product, not copied: the flight program (``FlightProgram.build``: reference, landing
schedule, obstacle plan phases, moving offsets, team references, the formation heading of
``rotate_with_heading``), each epoch's neighbours and hops (``leader_hops_of``), the control step's
configuration (``control_config``), a neighbour's input (``gcs.agents.steps._neighbour_input``) and
``control_step`` with each agent's disturbance estimate carried from step to step. What a lockstep
agent has when it computes is kept: its neighbours' positions and velocities of the same step
(rounded to float32, as MAVLink carries them) and the feed-forward they published one step earlier.

It is judged the way a run is: the epochs and phases go through the supervisor's ``Timeline`` into
an ``epochs.jsonl``, the Fleet's telemetry (what the vehicles' sensors report, never a controller's
belief) and its STATUSTEXT events become the run's vehicle telemetry, ``compute_metrics`` makes
``metrics.json`` and ``gcs.run.verdict.judge`` names every broken limit.

Left out, so not tested here: MAVLink, zenoh, epoch announcements, preflight and arming, holds and
re-plans at unmapped obstacles (a generated mission has none), the agents' reactions to a lost
neighbour and the loss epochs (a crashed vehicle stays in the loop; the verdict reports the crash).
Figures: S1 flown this way gives the real run's convergence 1.64 s after lift-off and steady RMS
0.006 m; ``tests/scenarios/missions/v-north-then-east.yaml`` 0.056 m (the run: 0.057 m).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs.agents.steps import _neighbour_input
from gcs.cli.main import main as cli_main
from gcs.core.plan import Plan
from gcs.core.vehicle_control import control_step
from gcs.flight.plan import NOMINAL_START_T_US, control_config, leader_hops_of
from gcs.flight.program import FlightProgram
from gcs.flight.switching import mission_plan
from gcs.results.report import (
    CRUISE_PHASE,
    LAND_PHASE,
    TAKEOFF_PHASE,
    Run,
    compute_metrics,
    metrics_json,
    read_timeline,
    spec_from_mission,
)
from gcs.results.run_info import BUILTIN_LOCKSTEP
from gcs.results.telemetry import StatusEvent, VehicleTelemetry
from gcs.run.timeline import Timeline
from gcs.run.verdict import judge
from protocols.codec import NeighbourState, Role, StateFlags
from protocols.frames import normalised_thrust
from protocols.mavlink_profile import PARAM_MASS_KG, PARAM_MAX_THRUST_N, CopterMode
from protocols.mission import Mission, load_mission
from sitl.factory import build_fleet

LANDING_S = 4.0
"""How long the vehicles are flown on after the touchdown step (LAND: down and disarmed)."""


@dataclass(frozen=True)
class Checked:
    """What ``swarm-gcs check`` says of a file: the mission and its plan, or the refusal."""

    mission: Mission | None
    plan: Plan | None
    refusal: str | None


def check_mission(path: Path) -> Checked:
    """What ``swarm-gcs check PATH`` says, run as the command itself (``gcs.cli.main.main``): the
    refusal it prints, or, when it accepts, the mission and its obstacle plan to fly (planned again:
    the planner is deterministic, so it is the plan ``check`` made)."""
    printed, errors = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(errors):
        status = cli_main(["check", str(path)])
    if status != 0:
        return Checked(None, None, errors.getvalue().strip() or printed.getvalue().strip())
    mission = load_mission(path)
    return Checked(mission, mission_plan(mission, str(path)), None)


@dataclass(frozen=True)
class InProcessRun:
    """A mission flown in process.

    Attributes:
        metrics: ``metrics.json`` as a run would write it (``gcs.results.report``).
        reasons: the verdict's sentences, one per broken limit (empty: every limit kept).
        flown_s: simulated seconds flown from the start step.
        wall_s: wall-clock seconds it took.
    """

    metrics: dict
    reasons: list[str]
    flown_s: float
    wall_s: float


@dataclass
class _Log:
    """Per control step: time (s), then (N, 3) positions, velocities, attitudes, (N,) armed and mode."""

    t_s: list[float] = dataclasses.field(default_factory=list)
    pos: list[np.ndarray] = dataclasses.field(default_factory=list)
    vel: list[np.ndarray] = dataclasses.field(default_factory=list)
    euler: list[np.ndarray] = dataclasses.field(default_factory=list)
    armed: list[np.ndarray] = dataclasses.field(default_factory=list)
    mode: list[np.ndarray] = dataclasses.field(default_factory=list)
    events: list[tuple[int, StatusEvent]] = dataclasses.field(default_factory=list)

    def sample(self, fleet) -> tuple[np.ndarray, np.ndarray]:
        """Log the step's telemetry; positions and velocities as MAVLink carries them (float32)."""
        telemetry = fleet.telemetry()
        self.t_s.append(telemetry.t_us / 1e6)
        self.pos.append(np.asarray(telemetry.pos_enu_m, dtype=np.float32).astype(float))
        self.vel.append(np.asarray(telemetry.vel_enu_mps, dtype=np.float32).astype(float))
        self.euler.append(np.array(telemetry.euler_rad))
        self.armed.append(np.array(telemetry.armed, dtype=bool))
        self.mode.append(np.array(telemetry.mode, dtype=np.int64))
        return self.pos[-1], self.vel[-1]

    def step(self, fleet, period_us: int) -> None:
        for event in fleet.step(period_us):
            self.events.append((event.index, StatusEvent(event.t_us / 1e6, int(event.severity), event.text)))

    def telemetry(self, index: int, sysid: int) -> VehicleTelemetry:
        t = np.array(self.t_s)
        empty = np.zeros(0)
        return VehicleTelemetry(
            sysid=sysid,
            t_s=t,
            pos_enu_m=np.array([p[index] for p in self.pos]),
            vel_enu_mps=np.array([v[index] for v in self.vel]),
            att_t_s=t,
            euler_rad=np.array([e[index] for e in self.euler]),
            motor_t_s=empty,
            motor_fraction=np.zeros((0, 4)),
            wind_t_s=empty,
            wind_enu_mps=np.zeros((0, 3)),
            status_t_s=t,
            armed=np.array([a[index] for a in self.armed]),
            mode=np.array([m[index] for m in self.mode]),
            landed_t_s=empty,
            landed_state=np.zeros(0, dtype=np.int64),
            global_t_s=empty,
            geodetic=np.zeros((0, 3)),
            global_vel_enu_mps=np.zeros((0, 3)),
            clock_stamp_us=np.zeros(0, dtype=np.int64),
            clock_record_us=np.zeros(0, dtype=np.int64),
            events=tuple(e for i, e in self.events if i == index),
        )


def _state(sysid: int, t_us: int, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> NeighbourState:
    """A neighbour's state as its agent publishes it (only what the control step reads matters)."""
    return NeighbourState(
        seq=0,
        t_us=t_us,
        sysid=sysid,
        pos_enu_m=tuple(float(c) for c in pos),
        vel_enu_mps=tuple(float(c) for c in vel),
        acc_enu_mps2=tuple(float(c) for c in acc),
        euler_rad=(0.0, 0.0, 0.0),
        thrust_n=0.0,
        role=Role.FOLLOWER,
        team=0,
        formation_epoch=0,
        flags=StateFlags.ARMED | StateFlags.OFFBOARD,
    )


def fly_in_process(mission: Mission, plan: Plan | None, neighbour_delay_steps: int = 0) -> InProcessRun:
    """Fly ``mission`` (obstacle plan ``plan``, None without obstacles) and judge it (module docstring).

    ``neighbour_delay_steps``: every agent has its neighbours' states that many control steps old
    (extrapolated to the step by ``_neighbour_input``, as a real-time agent's are), its own fresh:
    the control law's own sensitivity to a network's delay, with no network
    (``benchmarks/delay_in_process.py``).
    """
    wall_start = time.monotonic()
    period = mission.timing.control_period_us
    sysids = mission.system_ids()
    program = FlightProgram.build(mission, plan, NOMINAL_START_T_US)
    fleet = build_fleet(len(sysids), mission.world(), mission.timing.physics_step_us, mission.timing.seed)
    max_thrust = fleet.get_param(PARAM_MAX_THRUST_N)
    config = control_config(mission, fleet.get_param(PARAM_MASS_KG), max_thrust)
    log = _Log()
    while fleet.time_us < program.flight.start_t_us:  # on the ground, disarmed, until the start step
        log.sample(fleet)
        log.step(fleet, period)
    for i in range(len(sysids)):
        fleet.set_mode(i, CopterMode.GUIDED)
        fleet.arm(i)
    yaw0 = np.array(fleet.telemetry().euler_rad)[:, 2]
    published = np.zeros((len(sysids), 3))
    disturbance: list = [None] * len(sysids)  # each agent's wind estimate, carried step to step
    epochs = {n: program.epoch(n) for n in range(program.first_epoch, program.next_free_epoch)}
    pinned = {n: program.pinned(e) for n, e in epochs.items()}
    hops = {n: leader_hops_of(e, pinned[n]) for n, e in epochs.items()}
    published_states: list[dict[int, NeighbourState]] = []  # the last neighbour_delay_steps + 1 steps'
    while fleet.time_us < program.flight.touchdown_t_us:
        t_us = fleet.time_us
        pos, vel = log.sample(fleet)
        number = program.number_at(t_us)
        epoch, hop = epochs[number], hops[number]
        moving = program.offsets_at(number, t_us)
        offsets = epoch.offsets_enu_m if moving is None else moving.offsets_m
        heading = program.formation_heading_at(t_us)
        now = {s: _state(s, t_us, pos[k], vel[k], published[k]) for k, s in enumerate(sysids)}
        published_states.append(now)
        del published_states[: -(neighbour_delay_steps + 1)]
        states = published_states[0]
        outputs = []
        for k, own in enumerate(sysids):
            neighbours = sorted(j for i, j in epoch.edges if i == own)
            outputs.append(
                control_step(
                    pos[k],
                    vel[k],
                    offsets[own],
                    [
                        _neighbour_input(states[j], offsets, moving, own, hop[j] < hop[own], t_us=t_us)
                        for j in neighbours
                    ],
                    program.pinned_reference(epoch, own, t_us),
                    config=config,
                    yaw_setpoint_rad=float(yaw0[k]) if heading is None else heading,
                    hops_to_leader=hop[own],
                    t_s=t_us * 1e-6,
                    disturbance=disturbance[k],
                )
            )
        for k, output in enumerate(outputs):
            disturbance[k] = output.disturbance
            thrust = float(normalised_thrust(output.thrust_n, max_thrust))
            fleet.set_attitude_target(k, output.euler_rad, thrust)
            published[k] = output.feed_forward_enu_mps2
        log.step(fleet, period)
    for i in range(len(sysids)):
        fleet.land(i)
    landed_by_us = fleet.time_us + round(LANDING_S * 1e6)
    while fleet.time_us < landed_by_us:
        log.sample(fleet)
        log.step(fleet, period)
    metrics = _metrics(mission, program, log)
    return InProcessRun(
        metrics,
        judge(metrics, mission),
        (program.flight.touchdown_t_us - program.flight.start_t_us) / 1e6,
        time.monotonic() - wall_start,
    )


def _metrics(mission: Mission, program: FlightProgram, log: _Log) -> dict:
    """``metrics.json`` of the flight: the timeline as the supervisor writes it, read back, and the
    logged telemetry, through ``compute_metrics`` and the file's own rounding."""
    with tempfile.TemporaryDirectory(prefix="inprocess-") as directory:
        path = Path(directory) / "epochs.jsonl"
        timeline = Timeline(path)
        for epoch in program.epochs():
            timeline.add_epoch(epoch, program.offsets_track(epoch.epoch), program.settled_t_us(epoch.epoch))
        timeline.add_phase(TAKEOFF_PHASE, program.flight.start_t_us)
        if program.schedule is not None:
            timeline.add_phase(CRUISE_PHASE, program.schedule.path_start_t_us)
        timeline.add_phase(LAND_PHASE, program.flight.land_t_us)
        epochs, phases = read_timeline(path)
    vehicles = {sysid: log.telemetry(k, sysid) for k, sysid in enumerate(mission.system_ids())}
    info = dataclasses.replace(BUILTIN_LOCKSTEP, energy=None)  # no rotor PWM logged here
    run = Run(Path("in-process"), vehicles, epochs, phases, spec_from_mission(mission), info)
    return json.loads(metrics_json(compute_metrics(run)))
