"""An agent's control steps, from arming to the touchdown step, as the step driver runs them.

:class:`GroundSteps` streams "stay on the ground" setpoints, arms the vehicle (PX4: first switches
it to OFFBOARD) and waits for the start; :class:`FlightSteps` flies the formation from the first
step at or after the start. Both run on the process's step driver (:mod:`gcs.agents.step_driver`)
and reach the vehicle and the neighbour channel only through the agent's step interface,
:class:`StepHost` (what :class:`gcs.agents.agent.Agent` offers them), so that the agent's life
(preflight, landing) and its steps are two parts with a contract between them.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from gcs.agents.fence_guard import FenceGuard
from gcs.agents.loss_watch import LossWatch
from gcs.agents.neighbours import NeighbourChannel
from gcs.agents.partition_watch import FlewOn, PartitionWatch
from gcs.agents.step_driver import StepNeed
from gcs.core.disturbance import DisturbanceEstimate
from gcs.core.gains import ControlConfig
from gcs.core.reference import ReferenceSample
from gcs.core.stalls import StallLedger
from gcs.core.vehicle_control import NeighbourInput, control_step
from gcs.flight.hold import Hold
from gcs.flight.loss import is_loss_epoch
from gcs.flight.obstacle_watch import ObstacleWatch
from gcs.flight.partition import (
    burst_start,
    is_partition_epoch,
    partition_cause,
    partition_hold,
    rejoin_hold,
    rejoin_resume_step,
)
from gcs.flight.plan import leader_hops_of
from gcs.flight.program import FlightProgram
from gcs.flight.replan import hold_epoch
from gcs.flight.switching import MovingOffsets, check_epoch_topology
from gcs.vehicle.preflight import Prepared
from gcs.vehicle.router import CommandError, PendingCommand, Router, arm_command
from gcs.vehicle.view import MAX_EXTRAPOLATION_US
from protocols.codec import FormationEpoch, NeighbourState, StateFlags
from protocols.errors import UserError
from protocols.frames import normalised_thrust, quaternion_ned_from_paper_floats
from protocols.mavlink_dialect import mavlink
from protocols.mission import Mission

Vector3 = tuple[float, float, float]
_HOLDING_BIT = int(StateFlags.HOLDING)  # tested as a plain int: an IntFlag operation costs ~1 us
_FAILSAFE_STATES = frozenset((mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY))
_ARM_ATTEMPTS = 3  # an arm refused this often (a second apart, before the start) is final
_ARM_RETRY_S = 1.0
# In real time, how often the last loss epoch flown (or the rejoin in force) is announced again
# (swarm-clock microseconds): an announcement is published once, and a vehicle whose link stalled
# through it (or on the other side of a partition healing) never heard it.
_REPEAT_LOSS_US = 1_000_000


class StepHost(Protocol):
    """What the steps need of their agent: the vehicle's state for the step, and its actions.

    ``pos_enu``, ``vel_enu`` and ``euler`` are the vehicle's state fixed for the current step by
    :meth:`take_sample` (mission frame, paper Euler angles); ``acc_feed`` and ``thrust_n`` are what
    the agent publishes with its next state (its feed-forward for the neighbours, its thrust).
    """

    sysid: int
    name: str
    mission: Mission
    lockstep: bool
    prepared: Prepared | None
    pos_enu: Vector3
    vel_enu: Vector3
    euler: Vector3
    acc_feed: Vector3
    thrust_n: float

    def take_sample(self, t_us: int) -> None: ...
    def now_ms(self) -> int | None: ...
    def next_due_s(self) -> float | None: ...
    def due_step(self) -> int | None: ...
    def read_vehicle(self, router: Router, timeout_s: float) -> None: ...
    def housekeep(self, router: Router, *, flying: bool = False) -> None: ...
    def publish_state(
        self, channel: NeighbourChannel, t_ms: int, epoch: FormationEpoch | None, flags: StateFlags
    ) -> None: ...
    def step_need(self, channel: NeighbourChannel, t_us: int, *, exact: bool) -> StepNeed | None: ...
    def check_neighbours_reached(self, channel: NeighbourChannel, t_us: int) -> None: ...
    def neighbour_states(
        self, channel: NeighbourChannel, t_us: int, absent: frozenset[int] = frozenset()
    ) -> dict[int, NeighbourState]: ...
    def own_silence_us(self, t_us: int) -> int | None: ...
    def send_ground_setpoint(self, router: Router, t_ms: int) -> None: ...
    def send_setpoint(self, router: Router, t_ms: int, q_wxyz: tuple[float, ...], thrust: float) -> None: ...
    def epoch_due(
        self, channel: NeighbourChannel, program: FlightProgram, epoch: FormationEpoch, t_us: int
    ) -> FormationEpoch | None: ...
    def begin_hold(
        self, program: FlightProgram, hold: FormationEpoch, t_us: int, *, detected: bool
    ) -> Hold: ...
    def hold_epoch_announced(
        self, channel: NeighbourChannel, program: FlightProgram, t_us: int
    ) -> FormationEpoch: ...
    def autopilot_words(self, *, since: int | None = None) -> str: ...
    def silence_cause(self) -> str: ...
    def text_mark(self) -> int: ...


class FlightEnded(Exception):  # noqa: N818 (control flow, not an error)
    """Leaves the flight loop; carries the outcome to report after landing."""

    def __init__(
        self, status: str, reason: str, lost: tuple[int, ...] = (), hold: Hold | None = None
    ) -> None:
        super().__init__(reason)
        self.status, self.reason, self.lost, self.hold = status, reason, lost, hold


class GroundSteps:
    """The agent's control steps from arming to the touchdown step, as the step driver runs them.

    On the ground (before the start step of epoch 0): every step publishes the state, waits in
    lockstep until the neighbours have reached it, and answers with zero thrust. The first answer
    goes out before the arm command (whose ACK is polled, not waited for), so that the vehicle
    follows our zero thrust from the step it arms instead of idling its motors for however long
    the command takes in wall time (which would make the energy metric differ between runs).
    Waiting for the neighbours keeps the clock no faster than the slowest agent, so nobody who
    arms late finds the start step past. From the start step: :class:`FlightSteps`.
    """

    def __init__(
        self,
        agent: StepHost,
        router: Router,
        channel: NeighbourChannel,
        *,
        config: ControlConfig,
        program: FlightProgram,
        start: FormationEpoch,
    ) -> None:
        self.agent, self.router, self.channel = agent, router, channel
        self.config, self.program, self.start = config, program, start
        self._armed = False
        # The arm command, sent with the first answer and acknowledged some steps later: the
        # driver must not wait on it, or every other vehicle of the process would miss setpoints.
        self._arming: PendingCommand | None = None
        self._flight: FlightSteps | None = None
        prepared = agent.prepared
        assert prepared is not None
        self.profile = prepared.profile
        # PX4 enters OFFBOARD only once setpoints stream: the ground steps switch it after that long.
        self._mode_pending: PendingCommand | None = None
        self._streaming_since_ms: int | None = None
        self._in_offboard = self.profile.stream_before_offboard_s == 0.0
        self.heartbeats_at_arm = 0
        self._arm_refusals = 0
        self._rearm_at_ms = -1

    @property
    def over(self) -> bool:
        return self._flight is not None and self._flight.over

    def next_due_s(self) -> float | None:
        return self.agent.next_due_s()

    def fileno(self) -> int:
        return self.router.link.fileno()

    def pump(self) -> None:
        self.agent.read_vehicle(self.router, 0.0)

    def due(self) -> int | None:
        return self.agent.due_step()

    def housekeep(self) -> None:
        self.agent.housekeep(self.router, flying=self._flight is not None)
        self._poll_arming()  # resends the arm command after a timeout even if no step comes
        if self._flight is not None:
            self._flight.housekeep()

    def begin(self, t_ms: int) -> StepNeed | None:
        agent, t_us = self.agent, t_ms * 1000
        if self._flight is None:
            agent.take_sample(t_us)
            start_t_us = self.start.switch_t_us
            if t_us < start_t_us:
                self._check_still_armed()
                flags = StateFlags.ARMED | StateFlags.OFFBOARD if self._armed else StateFlags.NONE
                agent.publish_state(self.channel, t_ms, None, flags)
                return agent.step_need(self.channel, t_us, exact=False)
            # The first step at or after the start (in real time a tick rarely falls on it exactly).
            if not self._armed:
                raise FlightEnded(
                    "failed",
                    f"{agent.name} was not armed by the start at t={start_t_us / 1e6:.2f} s"
                    f"{agent.autopilot_words()}",
                )
            self._flight = FlightSteps(self)
        return self._flight.begin(t_ms)

    def finish(self, t_ms: int) -> None:
        if self._flight is not None:
            self._flight.finish(t_ms)
            return
        agent = self.agent
        if agent.lockstep:
            agent.check_neighbours_reached(self.channel, t_ms * 1000)
        agent.send_ground_setpoint(self.router, t_ms)
        if self._streaming_since_ms is None:
            self._streaming_since_ms = t_ms
        if not self._in_offboard:
            self._switch_to_offboard(t_ms)
            return
        if self._arming is None and not self._armed and t_ms >= self._rearm_at_ms:
            self._arming = PendingCommand(self.router, *arm_command())
        self._poll_arming(t_ms)

    def _switch_to_offboard(self, t_ms: int) -> None:
        """PX4: once setpoints have streamed long enough, ask for OFFBOARD (polled, never waited on)."""
        assert self._streaming_since_ms is not None
        streamed_s = (t_ms - self._streaming_since_ms) / 1e3 / self.agent.mission.timing.speed_up
        if self._mode_pending is None and streamed_s >= self.profile.stream_before_offboard_s:
            self._mode_pending = PendingCommand(
                self.router,
                mavlink.MAV_CMD_DO_SET_MODE,
                self.profile.set_mode_params(self.profile.offboard_mode),
            )
        if self._mode_pending is not None:
            try:
                done = self._mode_pending.poll() is not None
            except CommandError as error:
                raise FlightEnded("failed", f"{error}{self.agent.autopilot_words()}") from None
            if done:
                self._mode_pending, self._in_offboard = None, True

    def _poll_arming(self, t_ms: int | None = None) -> None:
        """Armed once the vehicle has acknowledged.

        A refusal is tried again a second later while the start is at least that far away (an
        autopilot's check can fail for a moment, e.g. "Gyros inconsistent" while it settles); the
        last refusal ends the loop with the autopilot's words.
        """
        if self._arming is None:
            return
        try:
            done = self._arming.poll() is not None
        except CommandError as error:
            self._arming = None
            now_ms = t_ms if t_ms is not None else self.agent.now_ms() or 0
            retry_ms = now_ms + round(_ARM_RETRY_S * 1000 * self.agent.mission.timing.speed_up)
            self._arm_refusals += 1
            if self._arm_refusals >= _ARM_ATTEMPTS or retry_ms * 1000 >= self.start.switch_t_us:
                raise FlightEnded(
                    "failed", f"{error} ({self._arm_refusals} attempts){self.agent.autopilot_words()}"
                ) from None
            self._rearm_at_ms = retry_ms
            return
        if done:
            self._arming, self._armed = None, True
            self.heartbeats_at_arm = self.router.status.heartbeats

    def _check_still_armed(self) -> None:
        """An armed vehicle waiting for the start must stay armed (ArduPilot disarms one left idle on
        the ground after DISARM_DELAY); heartbeats from before the arm ACK do not count."""
        status = self.router.status
        if self._armed and status.heartbeats > self.heartbeats_at_arm and not status.armed:
            raise FlightEnded(
                "out",
                f"{self.agent.name} disarmed itself on the ground before the start"
                f"{self.agent.autopilot_words()}",
            )


class FlightSteps:
    """The formation flight's steps, from the start step to the touchdown step.

    Each step: adopt the epoch due (with an obstacle plan the epochs come at the steps the
    program fixes, offsets follow the phase, and a vehicle leading a team other than the swarm
    leader's tracks that team's planned path), look for unmapped obstacles, publish the state
    (:meth:`begin`); then, with the neighbours' states of the step, control and answer the vehicle
    (:meth:`finish`). An unmapped obstacle across the flight brings a hold epoch
    (:mod:`gcs.flight.replan`): the swarm holds, then flies on with the re-planned program, or descends
    and lands (``FlightEnded`` with status ``held``). A lost neighbour (:mod:`gcs.agents.loss_watch`)
    brings a loss epoch (:mod:`gcs.flight.loss`): the swarm flies on with the program repaired, or
    lands under ``safety.on_vehicle_loss: land`` (and during a hold, whose epochs it would cross).
    """

    def __init__(self, steps: GroundSteps) -> None:
        agent, config, program, epoch = steps.agent, steps.config, steps.program, steps.start
        self._agent, self._router, self._channel, self._config = agent, steps.router, steps.channel, config
        self._program, self._epoch = program, epoch
        self._yaw_rad = float(agent.euler[2])
        self._flags = StateFlags.ARMED | StateFlags.OFFBOARD
        self._max_thrust_n = config.thrust.max_thrust_n / agent.mission.safety.max_thrust_fraction
        self._pinned = program.pinned(epoch)  # the vehicles of the epoch with a reference
        self._hops = leader_hops_of(epoch, self._pinned)
        self._watch = ObstacleWatch(program)
        self._coming: tuple[FormationEpoch, bool] | None = None  # the hold epoch announced, and by us?
        self._hold: Hold | None = None
        self._linked: FormationEpoch | None = None
        self._linked_ids: frozenset[int] = frozenset()
        # What begin() fixed for its step, for finish().
        self._moving: MovingOffsets | None = None
        self._offsets: dict[int, tuple[float, float, float]] = {}
        self._reference: ReferenceSample | None = None
        self._heading: float | None = None  # the formation frame's heading this step (rotate_with_heading)
        self._disturbance: DisturbanceEstimate | None = None  # the wind estimate, carried step to step
        self._profile = steps.profile
        self._angle_boost = agent.prepared is not None and agent.prepared.angle_boost
        self._heartbeats_at_arm = steps.heartbeats_at_arm
        self._texts_at_start = agent.text_mark()  # the autopilot's words in flight explain a fault
        safety, period_us = agent.mission.safety, agent.mission.timing.control_period_us
        self._loss_us = round(safety.vehicle_loss_s * 1e6)
        # Real time only: in lockstep the clock waits for the agent, so its loop cannot miss steps.
        self._stalls = (
            None
            if agent.lockstep
            else StallLedger(period_us, min_stall_us=self._loss_us // 4, horizon_us=10 * self._loss_us)
        )
        self._losses = LossWatch(
            steps.channel, self._loss_us, period_us, program.flight.start_t_us, stalls=self._stalls
        )
        self._fly_on = safety.on_vehicle_loss == "continue"
        self._loss_coming: FormationEpoch | None = None  # a loss epoch announced, not yet flown
        self._absent: frozenset[int] = frozenset()  # neighbours of this step not waited for
        self._repeated_us = -_REPEAT_LOSS_US  # when the last loss epoch was last announced again
        self._before_loss: dict[int, FlightProgram] = {}  # the program flown before each loss epoch
        self._partition: PartitionWatch | None = None  # this side of a partition, while it holds
        self._rejoined: FormationEpoch | None = None  # the rejoin epoch (its hold: announced again)
        self._fence = FenceGuard.of(agent.mission, program.flight.land_t_us)
        self.over = False

    def _out_of_formation(self) -> tuple[str, StateFlags] | None:
        """Why the vehicle is no longer flying our setpoints, and the flags saying so, or None.

        Only heartbeats that came after the arm command's ACK count: one sent before it still
        shows the vehicle disarmed.
        """
        status, profile, name = self._router.status, self._profile, self._agent.name
        if status.heartbeats <= self._heartbeats_at_arm:
            return None
        words = self._agent.autopilot_words(since=self._texts_at_start)
        if status.system_status in _FAILSAFE_STATES:
            state = mavlink.enums["MAV_STATE"][status.system_status].name
            return f"{name} reports a failsafe ({state}), out of the formation{words}", StateFlags.FAILSAFE
        if status.mode != profile.offboard_mode:
            return (
                f"{name} left {profile.mode_name(profile.offboard_mode)}: it is in "
                f"{profile.mode_name(status.mode)} (a pilot or the autopilot changed it), out of the "
                f"formation; it is not ours to land{words}",
                StateFlags.ARMED if status.armed else StateFlags.NONE,
            )
        if not status.armed:
            return f"{name} disarmed in flight, out of the formation{words}", StateFlags.NONE
        return None

    def begin(self, t_ms: int) -> StepNeed | None:
        agent, channel, t_us = self._agent, self._channel, t_ms * 1000
        if self._stalls is not None:
            self._stalls.step(t_us)
        channel.watch_announced()
        agent.take_sample(t_us)
        out = self._out_of_formation()
        if out is not None:
            reason, flags = out
            # Tell the neighbours at once (a state without OFFBOARD), then stop streaming.
            agent.publish_state(channel, t_ms, self._epoch, flags)
            raise FlightEnded("out", reason, (agent.sysid,))
        breach = self._fence and self._fence.breach(agent.name, agent.pos_enu, agent.vel_enu, t_us)
        if breach:
            # Out of the formation at once (a state without OFFBOARD), then landed where it is.
            agent.publish_state(channel, t_ms, self._epoch, StateFlags.ARMED)
            raise FlightEnded("failed", f"geofence: {breach}; landing it", (agent.sysid,))
        self._check_own_link(t_ms)
        self._take_loss_epoch(t_us)
        if self._partition is not None:
            self._follow_partition(t_us)
        hold = self._hold
        if hold is not None and hold.replanned is not None and t_us >= hold.resume_t_us:
            self._program, self._hold = hold.replanned, None
            self._adopt(self._program.epoch(self._program.first_epoch))
            self._watch = ObstacleWatch(self._program)
        if self._hold is None and self._coming is not None and t_us >= self._coming[0].switch_t_us:
            announced, detected = self._coming
            self._adopt(announced, held=True)
            self._hold = agent.begin_hold(self._program, announced, t_us, detected=detected)
            self._coming = None
        hold, program = self._hold, self._program
        if hold is None:
            newer = agent.epoch_due(channel, program, self._epoch, t_us)
            if newer is not None:
                self._adopt(newer)
            if t_us >= program.flight.touchdown_t_us:
                self.over = True
                return None
        elif t_us >= hold.land_t_us:
            raise FlightEnded("held", hold.reason, hold=hold)
        epoch = self._epoch
        if epoch is not self._linked:  # a new epoch: its neighbours (the edge list is the swarm's)
            self._linked = epoch
            self._linked_ids = frozenset(j for i, j in epoch.edges if i == agent.sysid)
            self._losses.watch(self._linked_ids, t_us)
        found = self._losses.judge(t_us)
        if found:
            self._on_loss(found)
        if self._fly_on and set(self._losses.lost) - self._program.lost:
            self._announce_loss(t_us)
        elif (
            not agent.lockstep
            and t_us - self._repeated_us >= _REPEAT_LOSS_US
            and (again := self._announced_again()) is not None
        ):
            # Again for whoever missed it: a vehicle taken for lost while its link stalled hears it
            # when the link is back, and lands (it is out of the repaired formation).
            self._repeated_us = t_us
            self._channel.publish_epoch(again)
        self._absent = self._losses.absent & self._linked_ids
        waited = self._linked_ids - self._absent if agent.lockstep else self._linked_ids
        if waited != channel.neighbours:
            channel.set_neighbours(waited)
        if hold is None:
            self._moving = program.offsets_at(epoch.epoch, t_us)
            self._offsets = epoch.offsets_enu_m if self._moving is None else self._moving.offsets_m
            pinned = agent.sysid in self._pinned  # a follower needs no reference looked up
            self._reference = program.pinned_reference(epoch, agent.sysid, t_us) if pinned else None
            if self._coming is None:
                sighting = self._watch.look(agent.pos_enu, t_us, self._offsets)
                if sighting is not None and sighting.blocks:
                    cause = f"hold: {agent.name}: {sighting.describe(self._watch.margin_m)}"
                    self._coming = (hold_epoch(program, t_us, cause), True)
                    channel.publish_epoch(self._coming[0])
        else:
            self._moving, self._offsets, self._reference = None, hold.offsets_m, hold.reference_at(t_us)
        # Under rotate_with_heading the frame turns with the path; a hold keeps the heading it began at.
        self._heading = program.formation_heading_at(t_us) if hold is None else hold.heading_rad
        airborne = StateFlags.AIRBORNE if agent.pos_enu[2] > 0.2 else StateFlags.NONE
        holding = StateFlags.HOLDING if hold is not None or self._coming is not None else StateFlags.NONE
        agent.publish_state(channel, t_ms, epoch, self._flags | airborne | holding)
        return agent.step_need(channel, t_us, exact=True)

    def _adopt(self, epoch: FormationEpoch, *, held: bool = False) -> None:
        """Fly ``epoch`` from now on; ``held``: as a hold, whose references only its team leaders fly
        (a co-leader holds its slot as a follower)."""
        self._pinned = frozenset(epoch.leader_of_team.values()) if held else self._program.pinned(epoch)
        self._epoch, self._hops = epoch, leader_hops_of(epoch, self._pinned)

    def _announced_again(self) -> FormationEpoch | None:
        """What is announced again once a second in real time: the rejoin while its hold lasts, else
        the last loss epoch flown, else nothing. Nothing while this side of a partition holds: its
        epochs are its own side's, and heard by the other side once the network heals they would
        take numbers that side has still to give (its next loss, say)."""
        if self._rejoined is not None and self._hold is not None:
            return self._rejoined
        if self._partition is not None:
            return None
        program = self._program
        return program.epoch(program.losses[-1].number) if program.losses else None

    def housekeep(self) -> None:
        """In lockstep, end the flight when the own vehicle has gone silent in simulated time: the
        neighbours' states have run ``safety.vehicle_loss_s`` past its newest telemetry (they flew on
        without it), which no load on the CPU can bring about while its link lives.

        Raises:
            FlightEnded: ``link_lost``.
        """
        agent = self._agent
        own_ms = agent.now_ms()
        if not agent.lockstep or own_ms is None:
            return
        newest = [e[0].t_us for j in self._linked_ids if (e := self._channel.latest(j)) is not None]
        if newest and max(newest) - own_ms * 1000 >= self._loss_us:
            raise FlightEnded(
                "link_lost",
                f"{agent.name} has sent nothing since t={own_ms / 1e3:.2f} s while its neighbours flew "
                f"on for {self._loss_us / 1e6:g} s of simulated time (link lost)",
                (agent.sysid,),
            )

    def _check_own_link(self, t_ms: int) -> None:
        """In real time, a vehicle that has sent no position for ``safety.vehicle_loss_s`` is lost to
        the swarm: say so at once (a LINK_LOST state without OFFBOARD), so that the neighbours need
        not wait out the silence themselves, and end the flight.

        Raises:
            FlightEnded: ``link_lost``.
        """
        agent, t_us, stalls = self._agent, t_ms * 1000, self._stalls
        if stalls is None:
            return
        silence_us = agent.own_silence_us(t_us)
        if silence_us is None or stalls.watched_us(t_us - silence_us, t_us) < self._loss_us:
            return
        # Read the link once more first: this process may have been held up since it last read.
        agent.read_vehicle(self._router, 0.0)
        agent.take_sample(t_us)
        silence_us = agent.own_silence_us(t_us)
        assert silence_us is not None
        watched_us = stalls.watched_us(t_us - silence_us, t_us)
        if watched_us < self._loss_us:
            return
        held_s = (silence_us - watched_us) / 1e6
        held = f", {held_s:.2f} s of it while this agent was held up" if held_s > 0 else ""
        agent.publish_state(self._channel, t_ms, self._epoch, StateFlags.ARMED | StateFlags.LINK_LOST)
        raise FlightEnded(
            "link_lost",
            f"{agent.name} sent no position for {silence_us / 1e6:.2f} s{held} ({agent.silence_cause()})",
            (agent.sysid,),
        )

    def _on_loss(self, found: dict[int, str]) -> None:
        """Neighbours were found lost: fly on (the loss epoch follows), or land.

        Raises:
            FlightEnded: ``neighbour_lost`` under ``safety.on_vehicle_loss: land``, or during a
                hold (its epochs and a loss epoch would cross).
        """
        if self._fly_on and self._hold is None and self._coming is None:
            return
        lost = tuple(sorted(found))
        what = "; ".join(f"vehicle {j} {why}" for j, why in sorted(found.items()))
        raise FlightEnded(
            "neighbour_lost", f"{self._agent.name}: neighbours {list(lost)} lost ({what}); landing", lost
        )

    def _announce_loss(self, t_us: int) -> None:
        """Announce the loss epoch of the lost neighbours not yet repaired away, unless a loss epoch
        is already on its way (the vehicles it leaves out are announced once it has been flown).

        Raises:
            FlightEnded: ``neighbour_lost`` when the swarm would be left without a majority.
        """
        if self._loss_coming is not None:
            return
        program = self._program
        unrepaired = {j: why for j, why in self._losses.lost.items() if j not in program.lost}
        epoch = program.loss_epoch(t_us, unrepaired)
        left, before = program.flying_after(epoch.switch_t_us, frozenset(unrepaired))
        hold_s = self._agent.mission.safety.partition_hold_s
        if 2 * left <= before and hold_s > 0:  # the small side of a partition, maybe: it holds
            epoch = dataclasses.replace(epoch, cause=partition_cause(epoch.cause, left, before, hold_s))
        else:
            self._check_majority(epoch.switch_t_us, frozenset(unrepaired), epoch.cause)
        self._channel.publish_epoch(epoch)

    def _check_majority(self, switch_t_us: int, lost: frozenset[int], cause: str) -> None:
        """Land unless the vehicles left are more than half of those flying before this burst of
        losses (:mod:`gcs.flight.loss`: a network partition looks like a loss from both sides).

        Raises:
            FlightEnded: ``neighbour_lost``.
        """
        left, before = self._program.flying_after(switch_t_us, lost)
        if 2 * left <= before:
            raise FlightEnded(
                "neighbour_lost",
                f"{self._agent.name}: {left} of the {before} vehicles flying would be left ({cause}): no "
                "majority, as a network partition would look from either side; landing",
                tuple(sorted(lost)),
            )

    def _take_loss_epoch(self, t_us: int) -> None:
        """Note a loss epoch announced (by any agent), and fly the repaired program from its step.

        A partition epoch (:mod:`gcs.flight.partition`) is flown the same way, and its side holds from
        its step.

        Raises:
            FlightEnded: ``lost`` when the repair leaves this vehicle out (the swarm found it lost),
                ``failed`` when the announced epoch is not the repair this agent derives from it.
        """
        program, agent = self._program, self._agent
        announced = self._channel.epoch(program.next_free_epoch)
        partition = is_partition_epoch(announced)
        if not (partition or is_loss_epoch(announced)):
            self._loss_coming = None
            return
        assert announced is not None
        if partition and agent.sysid not in announced.team_of:
            # The other side of a partition holds without this one (heard as the network heals):
            # not this side's epoch to fly, nor a finding that this vehicle is lost.
            self._loss_coming = None
            return
        self._loss_coming = announced
        if t_us < announced.switch_t_us or self._hold is not None or self._coming is not None:
            return
        self._loss_coming = None
        in_force = program.epoch(program.number_at(announced.switch_t_us))
        lost = frozenset(in_force.team_of) - frozenset(announced.team_of)
        if not partition:
            self._check_majority(announced.switch_t_us, lost, announced.cause)
        after = program.after_loss(announced.epoch, announced.switch_t_us, lost, announced.cause)
        epoch = after.epoch(announced.epoch)
        if (epoch.leader_of_team, set(epoch.edges)) != (announced.leader_of_team, set(announced.edges)):
            raise FlightEnded(
                "failed",
                f"{agent.name}: the loss epoch {announced.epoch} announced ({announced.cause}) is not the "
                f"repair of epoch {in_force.epoch} without vehicles {sorted(lost)}",
            )
        try:
            check_epoch_topology(epoch)
        except UserError as error:
            raise FlightEnded("failed", f"{agent.name}: {error}") from None
        if agent.sysid not in epoch.team_of:
            raise FlightEnded(
                "lost",
                f"{agent.name} was found lost by the swarm ({announced.cause}); landing",
                (agent.sysid,),
            )
        self._before_loss[announced.epoch] = program
        self._program = after
        self._adopt(epoch, held=partition)
        self._watch = ObstacleWatch(after)
        if partition:
            before = self._before_loss[burst_start(after)]
            mission = after.mission
            self._partition = PartitionWatch(
                self._channel,
                agent.sysid,
                before,
                after.lost - before.lost,
                epoch.switch_t_us,
                fresh_us=self._loss_us,
                switch_after_us=(len(mission.vehicles) + 1) * mission.timing.control_period_us,
            )
            self._hold = partition_hold(after, epoch, agent.sysid, np.asarray(agent.pos_enu))

    def _follow_partition(self, t_us: int) -> None:
        """While this side of a partition holds: rejoin the rest at the rejoin epoch's step, or land
        when the rest flew on without it (:mod:`gcs.flight.partition`).

        Raises:
            FlightEnded: ``lost`` when the others flew on, or the rejoin came too late to fly.
        """
        watch, agent = self._partition, self._agent
        assert watch is not None
        answer = watch.step(t_us)
        if answer is None:
            return
        if isinstance(answer, FlewOn):
            raise FlightEnded(
                "lost",
                f"{agent.name}: the partition healed, but vehicles {list(answer.heard)} flew on without it "
                "(their side was the majority); landing",
                (agent.sysid,),
            )
        before = watch.before
        if t_us >= rejoin_resume_step(before, answer):
            raise FlightEnded(
                "lost",
                f"{agent.name} heard the rejoin epoch only after the swarm flew on ({answer.cause}); landing",
                (agent.sysid,),
            )
        self._losses.readmit(watch.lost)
        self._program, self._partition, self._rejoined = before, None, answer
        self._adopt(answer, held=True)
        self._watch = ObstacleWatch(before)
        self._hold = rejoin_hold(before, answer, agent.sysid, np.asarray(agent.pos_enu))

    def finish(self, t_ms: int) -> None:
        agent, t_us, hops = self._agent, t_ms * 1000, self._hops
        own = agent.sysid
        states = agent.neighbour_states(self._channel, t_us, self._absent)
        if (
            self._hold is None
            and self._coming is None
            and not is_partition_epoch(self._loss_coming)  # its side holds: no obstacle hold
            and any(
                int(s.flags) & _HOLDING_BIT and s.t_us >= self._program.flight.start_t_us
                for s in states.values()
            )
        ):
            self._coming = (agent.hold_epoch_announced(self._channel, self._program, t_us), False)
        neighbours = [
            _neighbour_input(s, self._offsets, self._moving, own, hops[s.sysid] < hops[own], t_us=t_us)
            for _, s in sorted(states.items())
        ]
        if self._reference is None and not any(n.upstream for n in neighbours):
            # Every neighbour towards its leader is gone (lost in one burst, before the repair
            # that would re-link it): nothing to follow, so it lands alone, saying so.
            raise FlightEnded(
                "failed",
                f"{agent.name}: no neighbour between it and its leader is left to follow "
                f"(heard {sorted(states) or 'none'} at t={t_us / 1e6:.2f} s); landing",
            )
        output = control_step(
            agent.pos_enu,
            agent.vel_enu,
            self._offsets[own],
            neighbours,
            self._reference,
            config=self._config,
            yaw_setpoint_rad=self._yaw_rad if self._heading is None else self._heading,
            hops_to_leader=hops[own],
            t_s=t_us * 1e-6,
            disturbance=self._disturbance,
        )
        self._disturbance = output.disturbance
        agent.acc_feed = output.feed_forward_enu_mps2
        agent.thrust_n = output.thrust_n
        euler = output.euler_rad.tolist()
        q = quaternion_ned_from_paper_floats(*euler)
        thrust = float(normalised_thrust(output.thrust_n, self._max_thrust_n))
        if self._angle_boost:
            thrust *= self._profile.thrust_factor(True, euler[0], euler[1])
        agent.send_setpoint(self._router, t_ms, q, thrust)


def _neighbour_input(
    state: NeighbourState,
    offsets: dict[int, tuple[float, float, float]],
    moving: MovingOffsets | None,
    own: int,
    upstream: bool,
    *,
    t_us: int,
) -> NeighbourInput:
    """What the control step takes of a neighbour's state, with the offsets of this step.

    The consensus reference is ``x̄ᵢ = avg(xⱼ + dᵢⱼ)``, ``dᵢⱼ = dᵢ − dⱼ``; when the offsets move (a
    transition, a path or trail team) its velocity is ``avg(vⱼ + ḋᵢⱼ)`` and its acceleration
    ``avg(aⱼ + d̈ᵢⱼ)``. Adding the relative offset rates to the neighbour's velocity and
    acceleration gives the control step exactly that, so a vehicle tracks a moving slot without
    lagging it.

    A state of an earlier step (real time: the neighbour's newest) is extrapolated by its velocity
    to step ``t_us``, at most 0.25 s; in lockstep every state is of the step itself.
    """
    pos, vel, acc = state.pos_enu_m, state.vel_enu_mps, state.acc_enu_mps2
    if state.t_us != t_us:
        dt_s = min(max(t_us - state.t_us, 0), MAX_EXTRAPOLATION_US) * 1e-6
        pos = (pos[0] + vel[0] * dt_s, pos[1] + vel[1] * dt_s, pos[2] + vel[2] * dt_s)
    if moving is not None:
        vel = np.add(vel, np.subtract(moving.rates_mps[own], moving.rates_mps[state.sysid]))
        acc = np.add(acc, np.subtract(moving.curvatures_mps2[own], moving.curvatures_mps2[state.sysid]))
    return NeighbourInput(pos, vel, acc, offsets[state.sysid], upstream)
