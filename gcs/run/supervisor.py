"""The mission run: start the simulator (or take the given endpoints), start one agent per vehicle,
announce the start, watch the flight, and judge it from the logged telemetry.

The supervisor flies nothing itself. It starts ``swarm-gcs sitl`` as a subprocess for the
mission's simulated vehicles (parsing its ``vehicle <sysid> tcp:...`` and ``ready`` lines), starts
the agents (threads of this process, or ``swarm-gcs agent`` processes), and joins the neighbour
channel as an observer (system id 255) to see the agents' published states. When every agent
has done its preflight it announces formation epoch 0 with the start step; it
writes the epoch and phase timeline (``epochs.jsonl``) and a copy of the mission beside the tlogs
the agents write, shows a progress line, lands everyone on Ctrl-C or at the time limit, and at the
end has :mod:`gcs.results.report` compute ``metrics.json`` and the figures from the logs. The run fails
(with the reason) on a preflight problem, a lost vehicle, a collision, a missed goal or the time
limit. A loss epoch an agent announces (:mod:`gcs.flight.loss`) makes it go on with the repaired
program, as the agents do: the timeline gets the repaired epochs, and the run fails naming every
vehicle the swarm flew on without (a vehicle lost is never an ok run, however well the rest flew;
the verdict judges the survivors).
"""

from __future__ import annotations

import json
import math
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs.agents.agent import AgentOutcome, AgentSettings, VehicleTap
from gcs.agents.neighbours import ChannelConfig, NeighbourChannel
from gcs.agents.runner import AgentRunner, AgentsMode
from gcs.agents.zenoh_security import mission_security
from gcs.flight.hold import Hold
from gcs.flight.loss import is_loss_epoch
from gcs.flight.mission_check import checked_plan
from gcs.flight.partition import (
    burst_start,
    is_partition_epoch,
    is_rejoin_epoch,
    rejoin_number,
    rejoin_resume_step,
    resumed,
)
from gcs.flight.plan import NOMINAL_START_T_US
from gcs.flight.program import FlightProgram
from gcs.flight.replan import replan
from gcs.results.files import ResultWriteError
from gcs.results.process import process_run
from gcs.results.report import CRUISE_PHASE, EPOCHS_FILENAME, LAND_PHASE, TAKEOFF_PHASE
from gcs.results.run_info import RunInfo, write_outcomes, write_run_info
from gcs.run.run_directory import prepare_run_directory
from gcs.run.sitl_process import SitlProcess
from gcs.run.timeline import Timeline
from gcs.run.verdict import judge
from gcs.vehicle.preflight import declared_profile
from gcs.vehicle.profiles import BUILTIN_SITL
from gcs.vehicle.view import mission_origin, wall_minus_monotonic_us
from protocols.codec import FormationEpoch
from protocols.errors import MissionFailedError, UserError
from protocols.mavlink_profile import GCS_SYSTEM_ID
from protocols.mission import load_mission
from protocols.mission_models import SITL

_START_MARGIN_US = 1_000_000  # simulated time left for arming between the announcement and the start
# In real time, arming is a command to a real autopilot (an ACK can take a second, PX4 first needs a
# second of setpoints), and the motors must spool up: a few seconds, well inside ArduPilot's 10 s
# DISARM_DELAY for a vehicle armed on the ground.
_REALTIME_START_MARGIN_S = 4.0
_PROGRESS_PERIOD_S = 0.5
_PREFLIGHT_TIMEOUT_S = 30.0
_PREFLIGHT_PER_VEHICLE_S = 0.5  # connecting, parameters and zenoh declarations grow with the swarm
_ANNOUNCE_AHEAD_US = 2_000_000  # simulated time by which an epoch is announced before its switch step


@dataclass
class RunResult:
    """What a mission run produced.

    Attributes:
        ok: the mission succeeded.
        reasons: why it failed (empty when ``ok``).
        out_dir: the run directory.
        metrics: the parsed ``metrics.json`` (empty if it could not be computed).
        outcomes: each agent's outcome, by system id.
        wall_s: wall-clock duration of the flight (start announcement to last landing).
        sim_s: simulated duration from the start to the last state an agent published.
        lockstep_wall_s: wall-clock time from the start to the touchdown step: the formation
            flight proper, which lockstep paces (the landing after it runs at the idle pace).
        lockstep_sim_s: simulated time of the same span.
        incomplete: the result files that could not be written, one sentence each (a full disk, a
            read-only directory): the run's results are incomplete; the tlogs written are kept.
        lost: the vehicles the swarm flew on without (loss epochs), in the order they were lost.
    """

    ok: bool
    reasons: list[str]
    out_dir: Path
    metrics: dict = field(default_factory=dict)
    outcomes: dict[int, AgentOutcome] = field(default_factory=dict)
    wall_s: float = 0.0
    sim_s: float = 0.0
    lockstep_wall_s: float = 0.0
    lockstep_sim_s: float = 0.0
    incomplete: list[str] = field(default_factory=list)
    lost: tuple[int, ...] = ()


def free_tcp_port() -> int:
    """A TCP port on loopback that nobody listens on right now (bind port 0, read it, release it)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@dataclass(frozen=True)
class _RunView:
    """What the progress line needs to know of the flight."""

    epoch: FormationEpoch
    land_t_us: int
    start_t_us: int


class Supervisor:
    """One mission run (see the module docstring).

    Args:
        mission_path: the mission file (validated before anything starts).
        out_dir: the run directory; default the mission's ``outputs.directory``.
        agents: ``"threads"`` (one process), ``"processes"`` (one ``swarm-gcs agent`` each),
            ``"groups[:K]"`` (K ``swarm-gcs agent`` processes of contiguous system ids) or
            ``"external"`` (none: agents started elsewhere join the mission's zenoh endpoint); see
            :class:`gcs.agents.runner.AgentsMode`.
        progress: where to write the live progress line (None: nowhere).
        on_progress: called with the simulated time (s) at every progress tick (tests inject faults).
        taps: handed every vehicle's link and messages (:class:`gcs.agents.agent.VehicleTap`: MAVLink
            forwarding, the service's live view); only agents in this process have their links here.

    While :meth:`run` flies, :attr:`channel` is its observer channel (every vehicle's state), for
    whoever watches the run from another thread (the service's live view), and :attr:`sitl` the
    built-in SITL's child process when it runs one (tests hold it up to show lockstep waits).
    """

    def __init__(
        self,
        mission_path: str | Path,
        out_dir: str | Path | None = None,
        *,
        agents: str = "threads",
        progress: Callable[[str], None] | None = None,
        on_progress: Callable[[float], None] | None = None,
        taps: Sequence[VehicleTap] = (),
    ) -> None:
        self.mission_path = Path(mission_path)
        self.mission = load_mission(self.mission_path)
        self.sysids = self.mission.system_ids()
        self.out_dir = Path(out_dir if out_dir is not None else self.mission.outputs.directory)
        self.agents_mode = AgentsMode.parse(agents)
        self.agents_mode.check(self.mission)
        self.progress = progress
        self.on_progress = on_progress
        self.stop = threading.Event()
        self.runner: AgentRunner | None = None
        self.channel: NeighbourChannel | None = None
        self.sitl: SitlProcess | None = None
        self.taps = tuple(taps)
        if self.taps and self.agents_mode.kind != "threads":
            raise UserError(
                f"MAVLink forwarding needs the agents in this process (--agents threads), not "
                f"--agents {agents}: the vehicles' links would be in other processes."
            )
        # Each vehicle's pymavlink connection (the built-in SITL's ports once it has started).
        self.connections = {v.system_id: v.connection for v in self.mission.vehicles}
        self.preflight_timeout_s = _PREFLIGHT_TIMEOUT_S + _PREFLIGHT_PER_VEHICLE_S * len(
            self.mission.vehicles
        )
        if any(v.connection != SITL for v in self.mission.vehicles):
            # A real autopilot may need its whole readiness timeout (EKF, GPS, pre-arm checks) first.
            self.preflight_timeout_s += self.mission.autopilot.readiness_timeout_s
        # Planned and take-off checked before anything starts: no feasible path, or take-off lines
        # that cross, fail the run before anyone arms.
        self.plan = checked_plan(self.mission, str(self.mission_path), self.mission_path)
        # The neighbour channel's secrets file, checked before anything starts.
        zenoh_section = self.mission.zenoh
        self.channel_security = mission_security(zenoh_section.secrets, self.mission_path, self.mission.swarm)

    # --- the run ------------------------------------------------------------------------------

    def run(self) -> RunResult:
        """Fly the mission and judge it; Ctrl-C lands the swarm, then re-raises KeyboardInterrupt."""
        mission = self.mission
        # Before anything starts: a directory, writable, with room, holding no other run (claimed).
        duration_s = mission.timing.time_limit_s + self.preflight_timeout_s
        prepare_run_directory(self.out_dir, self.mission_path, mission, duration_s)
        listen = list(mission.zenoh.listen) or [f"tcp/127.0.0.1:{free_tcp_port()}"]
        observer = ChannelConfig(
            mode=mission.zenoh.mode,
            listen=listen,
            connect=list(mission.zenoh.connect),
            presence_timeout_s=mission.zenoh.presence_timeout_s,
            security=self.channel_security,
        )
        agent_channel = ChannelConfig(
            mode=mission.zenoh.mode,
            connect=list(mission.zenoh.connect) or listen,
            presence_timeout_s=mission.zenoh.presence_timeout_s,
            security=self.channel_security,
        )
        sitl = None
        interrupted = False
        with NeighbourChannel(mission.swarm, GCS_SYSTEM_ID, (), observer) as channel:
            self.channel = channel
            try:
                connections = self.connections
                if any(c == SITL for c in connections.values()):
                    sitl = self.sitl = SitlProcess.start(mission, self.out_dir)
                    connections.update(
                        {s: c for s, c in sitl.connections.items() if connections.get(s) == SITL}
                    )
                settings = {
                    sysid: AgentSettings(
                        connection,
                        agent_channel,
                        self.out_dir,
                        self.preflight_timeout_s,
                        say=_say if self.progress is not None else None,
                        taps=self.taps,
                    )
                    for sysid, connection in connections.items()
                }
                self.runner = self.agents_mode.runner(self.mission_path, mission, settings, self.stop)
                result = self._fly(channel)
            except KeyboardInterrupt:
                interrupted = True
                self.stop.set()
                result = RunResult(False, ["interrupted: the swarm was told to land"], self.out_dir)
                if self.runner is not None:
                    self.runner.join(self.preflight_timeout_s)
            except ResultWriteError as error:  # the run cannot be recorded: land, keep what is written
                self.stop.set()
                if self.runner is not None:
                    self.runner.join(self.preflight_timeout_s)
                landed = self.runner.outcomes() if self.runner is not None else {}
                result = RunResult(
                    False,
                    [f"results incomplete: {error} The swarm was told to land."],
                    self.out_dir,
                    outcomes=landed,
                    incomplete=[str(error)],
                )
            finally:
                if self.runner is not None:
                    self.runner.close()
                if sitl is not None:
                    sitl.stop()
        if (self.out_dir / EPOCHS_FILENAME).exists():
            self._judge(result)
        if interrupted:
            raise KeyboardInterrupt
        return result

    def _fly(self, channel: NeighbourChannel) -> RunResult:
        mission = self.mission
        assert self.runner is not None
        sysids = mission.system_ids()
        self.runner.start()
        start_t_us = self._wait_ready(channel, sysids)
        write_run_info(self.out_dir, self._run_info(channel))
        # Before the start the SITL paces in real time, and the start is only a margin ahead of the
        # newest state: writing run.json and the timeline (each fsynced) took 3.2 s of a 128-vehicle
        # run on a loaded host, and every agent then learnt of the start too late. So the start is
        # chosen again once run.json is written, and announced before the timeline is written.
        start_t_us = max(start_t_us, self._start_step(self._latest_states(channel)))
        program = FlightProgram.build(mission, self.plan, start_t_us)
        epoch, *pending = program.epochs()
        channel.publish_epoch(epoch)
        timeline = Timeline(self.out_dir / EPOCHS_FILENAME)
        timeline.add_epoch(epoch, program.offsets_track(epoch.epoch), program.settled_t_us(epoch.epoch))
        timeline.add_phase(TAKEOFF_PHASE, start_t_us)
        if program.schedule is not None:
            timeline.add_phase(CRUISE_PHASE, program.schedule.path_start_t_us)
        timeline.add_phase(LAND_PHASE, program.flight.land_t_us)
        wall_start = time.monotonic()
        limit_t_us = start_t_us + round(mission.timing.time_limit_s * 1e6)
        reasons: list[str] = []
        sim_t_us = start_t_us
        period_us = mission.timing.control_period_us
        last_flight_step_us = program.flight.touchdown_t_us - period_us
        lockstep_wall_s = 0.0
        next_progress = 0.0
        landing = False  # held with no re-plan: the swarm lands, nothing more is announced
        losses: dict[int, str] = {}  # the run's sentence of each loss epoch, by number
        before_loss: dict[int, FlightProgram] = {}  # the program flown before each loss epoch
        # This side of a partition holds: the program before the burst, the burst's first loss
        # epoch, and the step the hold ends at.
        partition: tuple[FlightProgram, int, int] | None = None
        # In real time a partition epoch first heard this long after its switch step is another
        # side's (a side announces its own N + 1 steps ahead); lockstep has no partitions.
        heard_late_us = (
            round(mission.safety.vehicle_loss_s * 1e6) if mission.timing.clock == "realtime" else None
        )
        while not self.runner.done():
            self.runner.join(0.05)
            sim_t_us = max([sim_t_us] + [s.t_us for s in self._latest_states(channel).values()])
            hold = None if landing or partition else channel.epoch(program.next_free_epoch)
            late = (
                heard_late_us is not None and hold is not None and sim_t_us - hold.switch_t_us > heard_late_us
            )
            if late and is_partition_epoch(hold):
                hold = None  # another side's, heard as the network healed: not this side's hold
            if partition is not None:  # this side of a partition holds: a rejoin, or the end of it
                before, first_loss, end_t_us = partition
                rejoin = channel.epoch(rejoin_number(before))
                if is_rejoin_epoch(rejoin):
                    assert rejoin is not None
                    partition, program = None, before
                    # The burst's vehicles are back: its losses (a sparse side may have flown one
                    # before it found the partition) are no losses of the run.
                    losses = {n: sentence for n, sentence in losses.items() if n < first_loss}
                    resume_t_us = rejoin_resume_step(before, rejoin)
                    go_on = self._go_on(channel, timeline, rejoin, resumed(before, rejoin), resume_t_us)
                    program, epoch, pending, last_flight_step_us, landing = go_on or (
                        program,
                        rejoin,
                        [],
                        resume_t_us,
                        True,
                    )
                elif sim_t_us >= end_t_us:  # nobody came back: the side descends and lands
                    timeline.add_phase(LAND_PHASE, end_t_us)
                    partition, last_flight_step_us, landing = None, end_t_us, True
            elif is_partition_epoch(hold):  # the vehicles here lost the majority: they hold for the rest
                assert hold is not None
                before_loss[hold.epoch] = program
                program, epoch = self._repaired(program, hold)
                timeline.hold(epoch, None)
                pending = []
                end_t_us = Hold.resume_step(mission, epoch.switch_t_us, mission.safety.partition_hold_s)
                first_loss = burst_start(program)
                partition = (before_loss[first_loss], first_loss, end_t_us)
            elif is_loss_epoch(hold):  # an agent found vehicles lost: the swarm flies on without them
                assert hold is not None
                before_loss[hold.epoch] = program
                program, epoch = self._after_loss(program, hold, timeline)
                pending = [program.epoch(n) for n in range(epoch.epoch + 1, program.next_free_epoch)]
                losses[hold.epoch] = self._loss_sentence(program, hold)
            elif hold is not None:  # an agent saw an unmapped obstacle across the flight
                resume_t_us = Hold.resume_step(program.mission, hold.switch_t_us)
                go_on = self._go_on(channel, timeline, hold, replan(program, hold, resume_t_us), resume_t_us)
                program, epoch, pending, last_flight_step_us, landing = go_on or (
                    program,
                    hold,
                    [],
                    resume_t_us,
                    True,
                )
            while pending and sim_t_us >= max(start_t_us, pending[0].switch_t_us - _ANNOUNCE_AHEAD_US):
                epoch = pending.pop(0)
                self._announce(channel, epoch, timeline, program)
            if sim_t_us >= last_flight_step_us and not lockstep_wall_s:
                lockstep_wall_s = time.monotonic() - wall_start
            if sim_t_us > limit_t_us and not self.stop.is_set():
                reasons.append(
                    f"time limit: the mission did not end within {mission.timing.time_limit_s:g} s"
                )
                self.stop.set()
            now = time.monotonic()
            if now >= next_progress:
                next_progress = now + _PROGRESS_PERIOD_S
                self._show_progress(
                    channel,
                    _RunView(epoch, program.flight.land_t_us, start_t_us),
                    sim_t_us,
                    now - wall_start,
                )
        if self.progress is not None:
            self.progress("\n")
        wall_s = time.monotonic() - wall_start
        outcomes = self.runner.outcomes()
        unwritten = _unwritten(lambda: write_outcomes(self.out_dir, outcomes))
        reasons.extend(f"results incomplete: {sentence}" for sentence in unwritten)
        if any(o.status == "held" for o in outcomes.values()):
            reasons.append("the swarm held and landed where it was: the mission was not flown to its goal")
        reasons.extend(losses.values())
        for sysid in sysids:
            outcome = outcomes.get(sysid)
            if outcome is None:
                failure = self.runner.failure_of(sysid)
                reasons.append(failure or f"vehicle {sysid}: its agent ended without a word (process died)")
            elif outcome.status != "landed" and not (outcome.status == "held" and not outcome.detected):
                reasons.append(outcome.reason)
        reasons = list(dict.fromkeys(reasons))  # the vehicles of one side of a partition say the same
        return RunResult(
            not reasons,
            reasons,
            self.out_dir,
            {},
            outcomes,
            wall_s,
            (sim_t_us - start_t_us) / 1e6,
            lockstep_wall_s,
            (last_flight_step_us - start_t_us) / 1e6 if lockstep_wall_s else 0.0,
            incomplete=unwritten,
            lost=tuple(sysid for loss in program.losses for sysid in sorted(loss.lost)),
        )

    def _go_on(
        self,
        channel: NeighbourChannel,
        timeline: Timeline,
        hold: FormationEpoch,
        after: FlightProgram | str,
        resume_t_us: int,
    ) -> tuple[FlightProgram, FormationEpoch, list[FormationEpoch], int, bool] | None:
        """After hold epoch ``hold`` (an obstacle's, or a rejoin's): the program flown on from
        ``resume_t_us`` announced, and what the run follows then (program, epoch, the epochs still to
        announce, the last flight step, landing); None when there is none (``after`` says why) and the
        swarm lands where it holds (the timeline records the hold and the landing)."""
        if not isinstance(after, FlightProgram):
            timeline.hold(hold, resume_t_us)
            return None
        timeline.hold(hold, None)
        epoch, *pending = after.epochs()
        self._announce(channel, epoch, timeline, after)
        timeline.add_phase(LAND_PHASE, after.flight.land_t_us)
        return (
            after,
            epoch,
            pending,
            after.flight.touchdown_t_us - self.mission.timing.control_period_us,
            False,
        )

    @staticmethod
    def _repaired(program: FlightProgram, loss: FormationEpoch) -> tuple[FlightProgram, FormationEpoch]:
        """The program repaired after loss (or partition) epoch ``loss``, as every agent derives it,
        and its epoch."""
        in_force = program.epoch(program.number_at(loss.switch_t_us))
        lost = frozenset(in_force.team_of) - frozenset(loss.team_of)
        after = program.after_loss(loss.epoch, loss.switch_t_us, lost, loss.cause)
        return after, after.epoch(loss.epoch)

    @classmethod
    def _after_loss(
        cls, program: FlightProgram, loss: FormationEpoch, timeline: Timeline
    ) -> tuple[FlightProgram, FormationEpoch]:
        """The program repaired after loss epoch ``loss`` and its epoch (:meth:`_repaired`); the
        timeline drops the epochs announced for switches after it and records the repair."""
        after, repaired = cls._repaired(program, loss)
        timeline.records = [
            r for r in timeline.records if not ("epoch" in r and r["time_us"] > loss.switch_t_us)
        ]
        timeline.add_epoch(repaired, after.offsets_track(loss.epoch), after.settled_t_us(loss.epoch))
        return after, repaired

    def _loss_sentence(self, program: FlightProgram, loss: FormationEpoch) -> str:
        """The run's reason for a loss: who was lost, why, and whom the swarm flew on with."""
        mission, event = self.mission, program.losses[-1]
        names = ", ".join(f"{mission.vehicle(s).name} (system id {s})" for s in sorted(event.lost))
        lead = ""
        if event.successor is not None:
            lead = f", led by {mission.vehicle(event.successor).name} (system id {event.successor})"
        left = len(mission.vehicles) - len(program.lost)
        return (
            f"vehicle loss: {names} lost; the swarm flew on without {'them' if len(event.lost) > 1 else 'it'}"
            f" from t={loss.switch_t_us / 1e6:.2f} s "
            f"with {left} vehicles{lead} ({loss.cause})"
        )

    @staticmethod
    def _announce(
        channel: NeighbourChannel, epoch: FormationEpoch, timeline: Timeline, program: FlightProgram
    ) -> None:
        """Publish a planned epoch ahead of its switch step and add it to ``epochs.jsonl``.

        The agents computed the same switch step from the mission and wait for this announcement
        there, so the whole swarm switches together at that step.
        """
        channel.publish_epoch(epoch)
        timeline.add_epoch(epoch, program.offsets_track(epoch.epoch), program.settled_t_us(epoch.epoch))

    def _run_info(self, channel: NeighbourChannel) -> RunInfo:
        """What the logs' clock and frame are, for the metrics (``run.json``).

        The built-in SITL's vehicles share its clock in lockstep and have the mission frame as
        their local frame; anything else is placed on the GCS's swarm clock and in the mission
        frame from its GLOBAL_POSITION_INT, whatever the agents believed in flight.
        """
        mission = self.mission
        declared = {sysid: declared_profile(mission, sysid) for sysid in self.sysids}
        builtin = {sysid for sysid, profile in declared.items() if profile is BUILTIN_SITL}
        everything_builtin = builtin == set(self.sysids)
        lockstep = mission.timing.clock == "lockstep"
        origin = None
        if not everything_builtin:
            leader = mission.leader_ids()[0]
            origin = mission_origin(mission, channel.stand_of(leader))
            deadline = time.monotonic() + self.preflight_timeout_s
            while origin is None and time.monotonic() < deadline and self.runner is not None:
                # The leader's agent publishes its stand just after its state: across a network the
                # state that made the swarm ready can come first (a 25 ms ± 6 ms link did that).
                self.runner.join(0.02)
                origin = mission_origin(mission, channel.stand_of(leader))
            if origin is None:
                raise MissionFailedError(
                    f"the leader (vehicle {leader}) never said where it stands: "
                    "the mission frame has no origin"
                )
        return RunInfo(
            clock="vehicle" if lockstep else "gcs",
            tlog_minus_swarm_us=None if lockstep else wall_minus_monotonic_us(),
            swarm_rate=1.0 if lockstep else mission.timing.speed_up,
            positions="local" if everything_builtin else "global",
            origin=origin,
            energy="rotor_pwm" if everything_builtin else None,
            autopilots={sysid: profile.kind for sysid, profile in declared.items() if profile is not None},
        )

    def _start_step(self, states: dict) -> int:
        """:data:`NOMINAL_START_T_US`, or the first whole step a start margin after the newest of
        ``states`` when that is later (the margin: simulated time for arming in lockstep, seconds of
        real time otherwise)."""
        timing = self.mission.timing
        margin_us = (
            _START_MARGIN_US
            if timing.clock == "lockstep"
            else round(_REALTIME_START_MARGIN_S * timing.speed_up * 1e6)
        )
        period = timing.control_period_us
        latest = max(s.t_us for s in states.values())
        return max(NOMINAL_START_T_US, -(-(latest + margin_us) // period) * period)

    def _latest_states(self, channel: NeighbourChannel) -> dict:
        states = {}
        for sysid in self.sysids:
            entry = channel.latest(sysid)
            if entry is not None:
                states[sysid] = entry[0]
        return states

    def _wait_ready(self, channel: NeighbourChannel, sysids: tuple[int, ...]) -> int:
        """Wait until every agent has done its preflight (it then publishes states); the start step.

        The start is :data:`gcs.agents.agent.NOMINAL_START_T_US` when the swarm is ready well before it
        (so runs replay exactly), else a little after the newest step seen.

        Raises:
            UserError: an agent failed preflight (naming the vehicle), or the timeout passed.
        """
        assert self.runner is not None
        deadline = time.monotonic() + self.preflight_timeout_s
        while True:
            failures = self.runner.failures() + [o.reason for o in self.runner.outcomes().values()]
            if failures:
                raise MissionFailedError("preflight failed: " + "; ".join(failures))
            states = self._latest_states(channel)
            if len(states) == len(sysids):
                return self._start_step(states)
            if time.monotonic() > deadline:
                missing = sorted(set(sysids) - set(states))
                raise MissionFailedError(
                    f"preflight failed: vehicles {missing} did not finish preflight within "
                    f"{self.preflight_timeout_s:g} s."
                )
            self.runner.join(0.02)

    def _show_progress(self, channel: NeighbourChannel, view: _RunView, sim_t_us: int, wall_s: float) -> None:
        if self.on_progress is not None:
            self.on_progress(sim_t_us / 1e6)
        if self.progress is None:
            return
        states = self._latest_states(channel)
        epoch = view.epoch
        leader = epoch.leader_of_team.get(0)
        worst = math.nan
        if leader in states:
            p0 = np.asarray(states[leader].pos_enu_m)
            errors = [  # the vehicles of the epoch (a lost one's last state is left out)
                float(np.linalg.norm(np.asarray(s.pos_enu_m) - p0 - np.asarray(epoch.offsets_enu_m[sysid])))
                for sysid, s in states.items()
                if sysid != leader and sysid in epoch.offsets_enu_m
            ]
            worst = max(errors, default=math.nan)
        phase = "takeoff/formation" if sim_t_us < view.land_t_us else "land"
        rtf = (sim_t_us - view.start_t_us) / 1e6 / wall_s if wall_s > 0 else 0.0
        self.progress(
            f"\rt={(sim_t_us - view.start_t_us) / 1e6:+7.2f} s  {phase:<17}  "
            f"worst formation error {worst:6.3f} m  "
            f"{rtf:5.1f}x real time"
        )

    def _judge(self, result: RunResult) -> None:
        """Compute metrics and figures from the logs and add every limit the flight broke
        (:func:`gcs.run.verdict.judge`: clearance, separation, collisions, goal, formation), so
        that a run is ok only when its telemetry shows it kept the mission's limits."""
        try:
            process_run(self.out_dir, figures=self.mission.outputs.plots)
            result.metrics = json.loads((self.out_dir / "metrics.json").read_text())
        except ResultWriteError as error:
            result.incomplete.append(str(error))
            result.reasons.append(f"results incomplete: {error}")
            result.ok = False
            return
        except UserError as error:
            result.reasons.append(f"metrics could not be computed: {error}")
            result.ok = False
            return
        result.reasons.extend(judge(result.metrics, self.mission))
        result.ok = not result.reasons and not result.incomplete


def _unwritten(write: Callable[[], object]) -> list[str]:
    """Run one result write: nothing when it was written, else its one-sentence failure (the run
    goes on to write what else it can: the results are then incomplete)."""
    try:
        write()
    except ResultWriteError as error:
        return [str(error)]
    return []


def _say(text: str) -> None:
    """A preflight line of an agent, on its own line of stderr."""
    sys.stderr.write(text + "\n")


def print_progress(text: str) -> None:
    """Write a progress fragment to stderr (the CLI passes this only when stderr is a terminal)."""
    sys.stderr.write(text)
    sys.stderr.flush()
