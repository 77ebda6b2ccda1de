"""One vehicle's agent: its own MAVLink link, its neighbours over the zenoh channel, and nothing else.

An agent shares no memory with the other agents and has no global view, so it runs the same in
the GCS process (a thread) or as its own process (``swarm-gcs agent``). Its life:

1. preflight (:mod:`gcs.vehicle.preflight`): connect, wait for a heartbeat, tell which autopilot
   it is (its profile), ask for the streams and check each answer, wait until the vehicle is ready
   (position, EKF origin, pre-arm checks), check its parameters and model, anchor its local frame
   in the mission frame and check it stands at its start, and switch to the offboard mode;
2. arm, and stream "stay on the ground" setpoints (zero thrust), publishing its state flagged
   ARMED | OFFBOARD so that the supervisor sees the swarm is ready; every vehicle streams, so the
   lockstep clock is held by all of them before anything moves;
3. from the first step at or after the start of formation epoch 0 (announced by the supervisor)
   fly: per step k, take own state(k) → publish it → wait for the neighbours' state(k) (lockstep)
   or take their latest, extrapolated to step k (real time) → ``control_step`` → send
   SET_ATTITUDE_TARGET; adopt a new epoch at its switch step;
4. at the end of the leader's reference (the schedule of :mod:`gcs.flight.plan`, which every agent
   computes identically from the mission) switch to LAND and wait for the vehicle to disarm.

Steps are times of the *swarm clock*. In lockstep that is the built-in SITL's clock (a step is a
telemetry stamp); in real time it is the GCS's monotonic clock (a step is a tick of it, every
control period), and each vehicle's telemetry is mapped onto it (:mod:`gcs.vehicle.view`).

A neighbour that stops publishing within the link-loss timeout or leaves the formation, a lost
own link, or a stop request (Ctrl-C) ends the flight with LAND, and the outcome says why. A vehicle
that leaves the offboard mode (a pilot, the autopilot's failsafe), disarms, or reports a failsafe
is out of the formation at the next step: the agent stops streaming to it (it is no longer ours
to land) and tells its neighbours with a state without the OFFBOARD flag.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs.agents.neighbours import ChannelConfig, NeighbourChannel, StepTimeoutError
from gcs.agents.step_driver import StepNeed, step_driver
from gcs.core.gains import ControlConfig
from gcs.core.reference import ReferenceSample
from gcs.core.vehicle_control import NeighbourInput, control_step
from gcs.flight.hold import Hold
from gcs.flight.obstacle_watch import ObstacleWatch
from gcs.flight.plan import (
    control_config,
    leader_hops_of,
)
from gcs.flight.program import FlightProgram
from gcs.flight.replan import hold_epoch, replan
from gcs.flight.switching import MovingOffsets, check_epoch_topology, mission_plan
from gcs.results.logs import TlogWriter, tlog_path
from gcs.vehicle.link import LinkClosedError, VehicleLink
from gcs.vehicle.preflight import (
    PreflightError,
    Prepared,
    check_parameters,
    enter_offboard,
    request_streams,
    resolve_profile,
    wait_for_control_rate,
    wait_until_ready,
)
from gcs.vehicle.profiles import AutopilotProfile
from gcs.vehicle.router import CommandError, LinkTimeoutError, PendingCommand, Router, arm_command
from gcs.vehicle.view import MAX_EXTRAPOLATION_US, VehicleView, frame_origin, swarm_clock_us
from protocols.codec import FormationEpoch, NeighbourState, Role, StandingPosition, StateFlags
from protocols.errors import UserError
from protocols.frames import (
    GeoPoint,
    normalised_thrust,
    quaternion_ned_from_paper_floats,
)
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import CopterMode
from protocols.mission import Mission

# SET_ATTITUDE_TARGET type_mask: attitude and thrust given, body rates ignored (bits 0-2).
_ATTITUDE_AND_THRUST = 0b0000_0111
# Thrust only (attitude bit 7 set too): on the ground the autopilot keeps a level attitude at its
# own heading, so no motor spins to turn the vehicle towards a heading we guessed.
_THRUST_ONLY = _ATTITUDE_AND_THRUST | 0b1000_0000
_UNUSED_Q = (1.0, 0.0, 0.0, 0.0)
_HOLDING_BIT = int(StateFlags.HOLDING)
_OFFBOARD_BIT = int(StateFlags.OFFBOARD)
_FAILSAFE_STATES = frozenset(
    (mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY)
)  # tested as a plain int: an IntFlag operation costs ~1 us
_HEARTBEAT_PERIOD_S = 1.0
_PRESENCE_PERIOD_MS = 1000  # simulated time between "preflight done" states before the start
_DISARM_WAIT_S = 90.0  # LAND from 10 m at 0.5 m/s, paced in real time, plus margin


@dataclass(frozen=True)
class AgentOutcome:
    """How an agent's flight ended.

    Attributes:
        sysid: the vehicle.
        status: ``landed`` (mission flown), ``aborted`` (stop requested, landed), ``neighbour_lost``
            (landed because a neighbour went silent or left the formation), ``link_lost`` (own
            vehicle silent), ``out`` (the vehicle left the offboard mode, disarmed or reported a
            failsafe: no longer ours to land), ``held`` (an unmapped obstacle blocked the flight:
            held, then landed where it was) or ``failed`` (preflight, a command refused, a fault).
        reason: one sentence for the report.
        lost: system ids of vehicles this agent found silent.
        landed: the vehicle was seen disarmed at the end (on the ground).
        hold_t_us: the step this vehicle began to hold at (``held`` only).
        detected: this vehicle's own detection caused the hold (its reason says what it saw).
    """

    sysid: int
    status: str
    reason: str
    lost: tuple[int, ...] = ()
    landed: bool = False
    hold_t_us: int | None = None
    detected: bool = False


@dataclass(frozen=True)
class AgentSettings:
    """Run-time settings an agent is given besides the mission.

    Attributes:
        connection: pymavlink connection string of the vehicle.
        channel: how to join the zenoh network.
        run_dir: where to write ``vehicle-<sysid>.tlog`` (None: no log).
        preflight_timeout_s: wall-clock wait for the first heartbeat and for the start epoch (the
            wait for a real autopilot's readiness is the mission's ``autopilot.readiness_timeout_s``).
        say: where preflight progress goes (a line each; None: nowhere).
    """

    connection: str
    channel: ChannelConfig
    run_dir: Path | None = None
    preflight_timeout_s: float = 20.0
    say: Callable[[str], None] | None = None


class _FlightEnded(Exception):  # noqa: N818 (control flow, not an error)
    """Leaves the flight loop; carries the outcome to report after landing."""

    def __init__(
        self, status: str, reason: str, lost: tuple[int, ...] = (), hold: Hold | None = None
    ) -> None:
        super().__init__(reason)
        self.status, self.reason, self.lost, self.hold = status, reason, lost, hold


class Agent:
    """The agent of one vehicle (see the module docstring).

    Args:
        mission: the validated mission.
        sysid: this agent's vehicle.
        settings: connection, channel and output settings.
        stop: set by the supervisor (or a signal handler) to land and stop.
        clock_s: monotonic wall clock in seconds (timeouts, heartbeats, neighbour ages).
    """

    def __init__(
        self,
        mission: Mission,
        sysid: int,
        settings: AgentSettings,
        *,
        stop: threading.Event | None = None,
        clock_s: Callable[[], float] = time.monotonic,
    ) -> None:
        self.mission = mission
        self.sysid = sysid
        self.settings = settings
        self.stop = stop or threading.Event()
        self.clock_s = clock_s
        self.name = f"vehicle {sysid} ({mission.vehicle(sysid).name})"
        self.lockstep = mission.timing.clock == "lockstep"
        self.period_us = mission.timing.control_period_us
        # The swarm clock: the simulator's (telemetry stamps) in lockstep, else the GCS's own.
        self.swarm_clock_us = None if self.lockstep else swarm_clock_us(mission.timing.speed_up)
        self.view: VehicleView | None = None
        self.prepared: Prepared | None = None
        self._answered_ms = -1
        self._published_ms = -1
        self._pos_enu = np.zeros(3)
        self._vel_enu = np.zeros(3)
        self._euler = np.zeros(3)
        self._acc_feed = np.zeros(3)  # published for the neighbours' feed-forward
        self._thrust_n = 0.0
        self._last_heartbeat_sent_s = -np.inf
        self._log: TlogWriter | None = None
        # The obstacle plan, recomputed from the mission exactly as the supervisor computes it.
        self._plan = mission_plan(mission)

    # --- the whole life -----------------------------------------------------------------------

    def run(self) -> AgentOutcome:
        """Preflight, fly the mission, land; returns how it ended (never raises for flight faults).

        Raises:
            UserError: the vehicle cannot be reached or never sends a heartbeat (preflight).
        """
        if self.settings.run_dir is not None:
            self._log = TlogWriter(tlog_path(self.settings.run_dir, self.sysid))
        try:
            link = VehicleLink(self.settings.connection, name=self.name, sink=self._log_message)
            try:
                router = Router(link, self.sysid, link_loss_timeout_s=self.mission.safety.link_loss_timeout_s)
                self.view = VehicleView(router, self.swarm_clock_us)
                neighbours = self.mission.neighbours()[self.sysid]
                with NeighbourChannel(
                    self.mission.swarm, self.sysid, neighbours, self.settings.channel
                ) as channel:
                    return self._run(router, channel)
            finally:
                link.close()
        finally:
            if self._log is not None:
                self._log.close()

    def _log_message(self, message: mavlink.MAVLink_message) -> None:
        if self._log is not None and message.get_srcSystem() == self.sysid:
            self._log.write(message)

    def _connected(self, router: Router, channel: NeighbourChannel) -> Prepared:
        """Wait for the first heartbeat, then preflight; a TCP connection the vehicle closes meanwhile
        (ArduPilot's SITL does so once while it boots) is opened again and preflight starts over.

        Raises:
            UserError: no heartbeat within the preflight timeout.
            PreflightError: see :meth:`_preflight`.
        """
        link, timeout_s = router.link, self.settings.preflight_timeout_s
        deadline_s = self.clock_s() + timeout_s
        while True:
            try:
                router.wait_heartbeat(max(deadline_s - self.clock_s(), 0.0))
                return self._preflight(router, channel)
            except LinkTimeoutError:
                if router.status.heartbeats:
                    raise
                raise UserError(
                    f"{self.name} at {self.settings.connection} sent no heartbeat within {timeout_s:g} s: "
                    "is the vehicle powered and the connection right?"
                ) from None
            except LinkClosedError:
                if not link.tcp or self.clock_s() > deadline_s:
                    raise
                self._say(f"{self.name}: the vehicle closed the connection; connecting again")
                while True:
                    try:
                        link.reopen()
                        break
                    except UserError:
                        if self.clock_s() > deadline_s:
                            raise
                        time.sleep(0.2)  # nobody listens yet: the autopilot is restarting its port

    def _run(self, router: Router, channel: NeighbourChannel) -> AgentOutcome:
        try:
            self.prepared = self._connected(router, channel)
            config = control_config(self.mission, self.prepared.mass_kg, self.prepared.max_thrust_n)
            epoch = self._wait_for_start(router, channel)
        except (CommandError, LinkTimeoutError, LinkClosedError, PreflightError) as error:
            return AgentOutcome(self.sysid, "failed", f"preflight of {self.name} failed: {error}")
        except _FlightEnded as ended:
            return AgentOutcome(self.sysid, "failed", f"preflight of {self.name} failed: {ended.reason}")
        try:
            program = FlightProgram.build(self.mission, self._plan, epoch.switch_t_us)
            step_driver().run(_Steps(self, router, channel, config=config, program=program, start=epoch))
        except _FlightEnded as ended:
            landed = self._land(router) if ended.status != "out" else not router.status.armed
            hold = ended.hold
            return AgentOutcome(
                self.sysid,
                ended.status,
                ended.reason,
                ended.lost,
                landed,
                hold.t_us if hold is not None else None,
                hold is not None and hold.detected,
            )
        except (CommandError, LinkTimeoutError, LinkClosedError, UserError) as error:
            landed = self._land(router)
            return AgentOutcome(
                self.sysid, "failed", f"{self.name}: {error}{self._autopilot_words()}", (), landed
            )
        except Exception as error:  # a fault of ours in flight: the vehicle is landed, never abandoned
            landed = self._land(router)
            return AgentOutcome(
                self.sysid, "failed", f"{self.name}: agent fault in flight: {error!r}", (), landed
            )
        if not self._land(router):
            return AgentOutcome(self.sysid, "failed", f"{self.name} did not disarm after landing")
        return AgentOutcome(self.sysid, "landed", f"{self.name} flew the mission and landed", landed=True)

    def _say(self, text: str) -> None:
        if self.settings.say is not None:
            self.settings.say(text)

    def _autopilot_words(self) -> str:
        """The autopilot's latest arming or pre-arm reasons, quoted for an error message."""
        view = self.view
        texts = view.reasons("Arm", "PreArm", "Disarm") if view is not None else []
        return f' (the autopilot said: "{"; ".join(texts[-3:])}")' if texts else ""

    def _preflight(self, router: Router, channel: NeighbourChannel) -> Prepared:
        """Profile, streams, readiness, parameters, frame and start check, offboard mode.

        Raises:
            PreflightError: the vehicle is not fit to fly the mission (the message says why).
        """
        view, mission, name = self.view, self.mission, self.name
        assert view is not None
        profile = resolve_profile(router, mission, self.sysid, name)
        real = profile.kind != "builtin_sitl" or not self.lockstep
        request_streams(router, view, profile, mission, name)
        wait_until_ready(
            router, view, profile, mission.autopilot.readiness_timeout_s, name=name, say=self._say
        )
        if real:
            wait_for_control_rate(router, view, profile, mission, name)
        prepared = check_parameters(router, profile, mission, self.sysid, name=name, say=self._say)
        self._anchor(router, channel, profile)
        if profile.stream_before_offboard_s == 0.0:  # PX4 switches once setpoints stream (ground steps)
            enter_offboard(router, view, profile, name, watch=real)
        return prepared

    def _anchor(self, router: Router, channel: NeighbourChannel, profile: AutopilotProfile) -> None:
        """Place the vehicle's local frame in the mission frame and check it stands at its start.

        The mission frame's origin is the mission's ``frame.origin``, else the first leader's home
        minus its start position (announced by the leader's agent on the channel: every agent
        derives the same origin from it). The built-in SITL's local frame is the mission frame.

        Raises:
            PreflightError: no origin within the preflight timeout, or the vehicle stands farther
                than ``frame.start_tolerance_m`` from its ``initial_position_m``.
        """
        view, mission = self.view, self.mission
        assert view is not None
        if profile.local_frame_is_mission_frame:
            view.anchor((0.0, 0.0, 0.0))
        else:
            origin = self._mission_origin(router, channel)
            offset = view.anchor_on(origin)
            self._say(
                f"{self.name}: EKF origin at ({offset[0]:.2f}, {offset[1]:.2f}, {offset[2]:.2f}) m "
                "in the mission frame"
            )
            router.pump(0.2)  # a position sample taken with the anchor in place
        start = mission.vehicle(self.sysid).initial_position_m
        error_m = view.distance_to(start)
        tolerance = mission.frame.start_tolerance_m
        if not error_m <= tolerance:
            x, y, z = view.pos_enu
            raise PreflightError(
                f"{self.name} stands {error_m:.2f} m from its initial_position_m {list(start)} (it is at "
                f"({x:.2f}, {y:.2f}, {z:.2f}) m in the mission frame; frame.start_tolerance_m is "
                f"{tolerance:g} m): move it there, or correct the mission"
            )

    def _mission_origin(self, router: Router, channel: NeighbourChannel) -> GeoPoint:
        """The mission frame's geodetic origin (see :meth:`_anchor`)."""
        mission = self.mission
        setting = mission.frame.origin
        if setting is not None:
            return GeoPoint(setting.lat_deg, setting.lon_deg, setting.alt_m)
        leader = mission.leader_ids()[0]
        deadline_s = self.clock_s() + self.settings.preflight_timeout_s
        while (stand := channel.stand_of(leader)) is None:
            self._publish_stand(channel)
            if self.clock_s() > deadline_s:
                raise PreflightError(
                    f"{self.name}: the leader (vehicle {leader}) did not announce where it stands within "
                    f"{self.settings.preflight_timeout_s:g} s, so the mission frame has no origin "
                    "(or give frame.origin in the mission)"
                )
            self._pump(router)
        return frame_origin(
            None,
            mission.vehicle(leader).initial_position_m,
            GeoPoint(stand.lat_deg, stand.lon_deg, stand.alt_m),
        )

    def _publish_stand(self, channel: NeighbourChannel) -> None:
        """Announce where the vehicle stands (its global position), if it has reported one."""
        view = self.view
        if view is not None and view.global_position is not None:
            g = view.global_position
            channel.publish_stand(StandingPosition(self.sysid, g.lat_deg, g.lon_deg, g.alt_m))

    # --- telemetry ----------------------------------------------------------------------------

    def take_sample(self, t_us: int) -> None:
        """Fix the vehicle's state for step ``t_us``: its newest sample, extrapolated to the step.

        In lockstep the step *is* the sample's stamp, so nothing moves; in real time the sample is
        up to a control period older than the tick (at most 0.25 s is extrapolated).
        """
        view = self.view
        assert view is not None
        self._pos_enu = view.position_at(t_us)
        self._vel_enu = view.vel_enu
        self._euler = view.euler

    def now_ms(self) -> int | None:
        """The swarm clock's current step in milliseconds (None in lockstep before any telemetry)."""
        if self.swarm_clock_us is None:
            assert self.view is not None
            return self.view.stamp_ms
        now_us = self.swarm_clock_us()
        return (now_us - now_us % self.period_us) // 1000

    def _read(self, router: Router, timeout_s: float) -> None:
        """Read and dispatch what the vehicle sent, waiting up to ``timeout_s`` for it.

        Raises:
            _FlightEnded: the vehicle closed the connection.
        """
        try:
            router.pump(timeout_s)
        except LinkClosedError as error:
            raise _FlightEnded("link_lost", str(error), (self.sysid,)) from None

    def _housekeep(self, router: Router) -> None:
        """End on a stop request or a silent vehicle; keep our heartbeat going.

        Raises:
            _FlightEnded: stop requested, or nothing from the vehicle for the link-loss timeout.
        """
        if self.stop.is_set():
            raise _FlightEnded("aborted", f"{self.name}: stop requested, landing")
        if router.link_lost():
            raise _FlightEnded(
                "link_lost",
                f"{self.name} sent nothing for {router.link_loss_timeout_s:g} s (link lost)",
                (self.sysid,),
            )
        now_s = self.clock_s()
        if now_s - self._last_heartbeat_sent_s >= _HEARTBEAT_PERIOD_S:
            router.send_heartbeat()
            self._last_heartbeat_sent_s = now_s

    def _pump(self, router: Router) -> None:
        """Read and dispatch what the vehicle sent (waiting up to 50 ms), then :meth:`_housekeep`."""
        self._read(router, 0.05)
        self._housekeep(router)

    def _due_step(self) -> int | None:
        """The step to begin now, or None: the newest telemetry stamp not answered yet (lockstep),
        the current tick of the swarm clock once a position sample has come (real time)."""
        t_ms = self.now_ms()
        if t_ms is None or t_ms <= self._answered_ms:
            return None
        assert self.view is not None
        return t_ms if self.view.stamp_ms is not None else None

    def next_due_s(self) -> float | None:
        """In real time, the monotonic second at which the next tick is due (None in lockstep)."""
        if self.swarm_clock_us is None:
            return None
        next_us = (
            self._answered_ms * 1000 if self._answered_ms >= 0 else self.swarm_clock_us()
        ) + self.period_us
        return time.monotonic() + (next_us - self.swarm_clock_us()) / 1e6 / self.mission.timing.speed_up

    def _step_need(self, channel: NeighbourChannel, t_us: int, *, exact: bool) -> StepNeed | None:
        """What step ``t_us`` waits for: the neighbours' states in lockstep, nothing in real time."""
        if not self.lockstep:
            return None
        return StepNeed(channel, t_us, exact, self.mission.safety.link_loss_timeout_s)

    def _publish(
        self, channel: NeighbourChannel, t_ms: int, epoch: FormationEpoch | None, flags: StateFlags
    ) -> None:
        team = epoch.team_of.get(self.sysid, 0) if epoch is not None else 0
        leader = epoch.leader_of_team.get(team) if epoch is not None else None
        role = (
            Role.LEADER
            if (leader == self.sysid or (epoch is None and self._is_initial_leader()))
            else Role.FOLLOWER
        )
        self._published_ms = t_ms
        channel.publish_state(
            NeighbourState(
                seq=channel.next_seq(),
                t_us=t_ms * 1000,
                sysid=self.sysid,
                pos_enu_m=self._pos_enu,
                vel_enu_mps=self._vel_enu,
                acc_enu_mps2=tuple(np.asarray(self._acc_feed, dtype=float).tolist()),
                euler_rad=self._euler,
                thrust_n=self._thrust_n,
                role=role,
                team=team,
                formation_epoch=epoch.epoch if epoch is not None else 0,
                flags=flags,
            )
        )

    def _is_initial_leader(self) -> bool:
        return self.sysid in self.mission.leader_ids()

    def _send_setpoint(
        self,
        router: Router,
        t_ms: int,
        q_wxyz: tuple[float, ...],
        thrust: float,
        mask: int = _ATTITUDE_AND_THRUST,
    ) -> None:
        """SET_ATTITUDE_TARGET answering step ``t_ms`` (NED quaternion, normalised thrust).

        Its ``time_boot_ms`` is the vehicle's own newest stamp: the step itself in lockstep (which
        is how the simulator knows what a setpoint answers), the vehicle's clock in real time.
        """
        stamp_ms = t_ms if self.swarm_clock_us is None else (self.view.stamp_ms if self.view else 0) or 0
        router.link.send(
            mavlink.MAVLink_set_attitude_target_message(
                stamp_ms & 0xFFFF_FFFF,
                self.sysid,
                router.target_component,
                mask,
                q_wxyz,
                0.0,
                0.0,
                0.0,
                thrust,
            )
        )
        self._answered_ms = t_ms

    def _send_ground_setpoint(self, router: Router, t_ms: int) -> None:
        """Zero thrust, attitude left to the autopilot: stay on the ground, motors stopped."""
        self._send_setpoint(router, t_ms, _UNUSED_Q, 0.0, _THRUST_ONLY)

    # --- phases -------------------------------------------------------------------------------

    def _wait_for_start(self, router: Router, channel: NeighbourChannel) -> FormationEpoch:
        """Publish "preflight done" (disarmed, on the ground) once a second until epoch 0 arrives.

        Nothing is armed and nothing holds the lockstep clock meanwhile, so vehicles that connect
        late still see time pass (heartbeats, telemetry) while the others wait; one state a second
        is enough for the supervisor to see us, and spares the channel a swarm's worth of states
        every step.
        """
        deadline_s = self.clock_s() + self.settings.preflight_timeout_s
        while True:
            epoch = channel.wait_for_epoch(0, 0.0)
            if epoch is not None:
                now_ms = self.now_ms()
                if now_ms is None or now_ms * 1000 >= epoch.switch_t_us:
                    raise _FlightEnded("failed", f"{self.name} learnt of the start step too late")
                return epoch
            self._pump(router)
            t_ms = self.now_ms()
            if t_ms is not None and (
                self._published_ms < 0 or t_ms - self._published_ms >= _PRESENCE_PERIOD_MS
            ):
                self.take_sample(t_ms * 1000)
                self._publish(channel, t_ms, None, StateFlags.NONE)
                self._publish_stand(channel)
            if self.clock_s() > deadline_s:
                raise _FlightEnded("failed", f"{self.name}: the supervisor never announced the start")

    def _begin_hold(self, program: FlightProgram, hold: FormationEpoch, t_us: int, *, detected: bool) -> Hold:
        """Hold from the hold epoch's step; the re-plan after it is computed now, as everyone does."""
        is_leader = hold.leader_of_team.get(hold.team_of[self.sysid]) == self.sysid
        cause = hold.cause if detected else f"{self.name} held with the swarm ({hold.cause})"
        return Hold.begin(
            program.mission,
            t_us,
            pos_enu_m=self._pos_enu,
            offsets_m=hold.offsets_enu_m,
            reference=program.reference_of(self.sysid, is_leader, t_us),
            replanned=replan(program, hold, Hold.resume_step(program.mission, t_us)),
            cause=cause,
            detected=detected,
        )

    def _hold_epoch_announced(
        self, channel: NeighbourChannel, program: FlightProgram, t_us: int
    ) -> FormationEpoch:
        """The hold epoch a holding neighbour's vehicle announced (waiting for it), checked.

        Raises:
            _FlightEnded: it did not come within the link-loss timeout, or it takes effect at a
                step already past, or its graph leaves a vehicle without a leader.
        """
        number = program.next_free_epoch
        timeout_s = self.mission.safety.link_loss_timeout_s
        if channel.wait_for_epoch(number, timeout_s) is None or (hold := channel.epoch(number)) is None:
            raise _FlightEnded("failed", f"{self.name}: a neighbour holds but hold epoch {number} never came")
        if hold.switch_t_us <= t_us:
            raise _FlightEnded("failed", f"{self.name} learnt of hold epoch {number} after its step")
        try:
            check_epoch_topology(hold)
        except UserError as error:
            raise _FlightEnded("failed", f"{self.name}: {error}") from None
        return hold

    def _epoch_due(
        self, channel: NeighbourChannel, program: FlightProgram, epoch: FormationEpoch, t_us: int
    ) -> FormationEpoch | None:
        """The epoch to adopt at step ``t_us`` (its topology checked), or None to keep ``epoch``.

        Without a plan, whatever newer epoch the channel holds for this step. With a plan, the next
        epoch is due at the step this agent computed for it: wait for its announcement (the
        supervisor sends it ahead, so this rarely waits) and check that it is the expected one.

        Raises:
            _FlightEnded: the announcement did not come in time, does not match the plan, or its
                neighbour graph leaves a vehicle without a leader.
        """
        if program.schedule is None:
            newer = channel.epoch_at(t_us)
            if newer is None or newer.epoch <= epoch.epoch or newer.epoch >= program.next_free_epoch:
                return None
        else:
            number = epoch.epoch + 1
            switch = program.switch_t_us(number)
            if switch is None or t_us < switch:
                return None
            timeout_s = self.mission.safety.link_loss_timeout_s
            if channel.wait_for_epoch(number, timeout_s) is None:
                raise _FlightEnded(
                    "failed",
                    f"{self.name}: formation epoch {number} was not announced within {timeout_s:g} s",
                )
            newer = channel.epoch(number)
            expected = program.epoch(number)
            if newer is None or (newer.switch_t_us, newer.formation) != (
                expected.switch_t_us,
                expected.formation,
            ):
                raise _FlightEnded(
                    "failed",
                    f"{self.name}: the announced epoch {number} does not match epoch {number} "
                    f"({expected.formation} at t={expected.switch_t_us / 1e6:.2f} s) of the plan computed "
                    "from the mission",
                )
        try:
            check_epoch_topology(newer)
        except UserError as error:
            raise _FlightEnded("failed", f"{self.name}: {error}") from None
        return newer

    def _neighbour_states(self, channel: NeighbourChannel, t_us: int) -> dict[int, NeighbourState]:
        """The neighbours' states for this step: of step k in lockstep, the fresh latest in real time.

        Never waits: the step driver finishes a step when its states are in, or at the timeout.
        """
        timeout_s = self.mission.safety.link_loss_timeout_s
        if self.lockstep:
            try:
                return channel.wait_for_step(t_us, 0.0)
            except StepTimeoutError as error:
                raise _FlightEnded(
                    "neighbour_lost",
                    f"{self.name}: neighbours {sorted(error.missing)} sent no state for "
                    f"t={t_us / 1e6:.2f} s within {timeout_s:g} s; landing",
                    tuple(sorted(error.missing)),
                ) from None
        # Real time: every neighbour's newest state, its age judged on the swarm clock (states carry
        # swarm time); one older than the age limit is still used (extrapolated at most 0.25 s by
        # _neighbour_input) until the link-loss timeout, so a late neighbour slows nobody down and
        # a follower never finds itself with no neighbour at all.
        usable: dict[int, NeighbourState] = {}
        silent = []
        timeout_us = timeout_s * 1e6
        for sysid in sorted(channel.neighbours):
            entry = channel.latest(sysid)
            if entry is None or t_us - entry[0].t_us > timeout_us:
                silent.append(sysid)
            else:
                usable[sysid] = entry[0]
        if silent:
            raise _FlightEnded(
                "neighbour_lost",
                f"{self.name}: neighbours {silent} sent no state for {timeout_s:g} s; landing",
                tuple(silent),
            )
        return usable

    def _check_neighbours_reached(self, channel: NeighbourChannel, t_us: int) -> None:
        """Check that every neighbour has published a state of step ``t_us`` or later.

        On the ground the clock runs free until the vehicles arm, so a neighbour may skip the very
        step we wait for; "reached" rather than "published exactly" cannot deadlock on that. Never
        waits, like :meth:`_neighbour_states`.
        """
        timeout_s = self.mission.safety.link_loss_timeout_s
        try:
            channel.wait_for_step_reached(t_us, 0.0)
        except StepTimeoutError as error:
            raise _FlightEnded(
                "neighbour_lost",
                f"{self.name}: neighbours {sorted(error.missing)} did not reach t={t_us / 1e6:.2f} s "
                f"within {timeout_s:g} s; landing",
                tuple(sorted(error.missing)),
            ) from None

    def _land(self, router: Router) -> bool:
        """Switch to LAND and wait (wall clock) for the vehicle to disarm; True once it has."""
        try:
            profile = self.prepared.profile if self.prepared is not None else None
            land_mode = profile.land_mode if profile is not None else int(CopterMode.LAND)
            params = profile.set_mode_params(land_mode) if profile is not None else (1.0, float(land_mode))
            router.command_long(mavlink.MAV_CMD_DO_SET_MODE, params)
            deadline_s = self.clock_s() + _DISARM_WAIT_S
            while router.status.armed and self.clock_s() < deadline_s and not router.link_lost():
                router.pump(0.1)
        except (CommandError, LinkTimeoutError, LinkClosedError):
            return False
        return not router.status.armed


class _Steps:
    """The agent's control steps from arming to the touchdown step, as the step driver runs them.

    On the ground (before the start step of epoch 0): every step publishes the state, waits in
    lockstep until the neighbours have reached it, and answers with zero thrust. The first answer
    goes out before the arm command (whose ACK is polled, not waited for), so that the vehicle
    follows our zero thrust from the step it arms instead of idling its motors for however long
    the command takes in wall time (which would make the energy metric differ between runs).
    Waiting for the neighbours keeps the clock no faster than the slowest agent, so nobody who
    arms late finds the start step past. From the start step: :class:`_Flight`.
    """

    def __init__(
        self,
        agent: Agent,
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
        self._flight: _Flight | None = None
        prepared = agent.prepared
        assert prepared is not None
        self.profile = prepared.profile
        # PX4 enters OFFBOARD only once setpoints stream: the ground steps switch it after that long.
        self._mode_pending: PendingCommand | None = None
        self._streaming_since_ms: int | None = None
        self._in_offboard = self.profile.stream_before_offboard_s == 0.0
        self.heartbeats_at_arm = 0

    @property
    def over(self) -> bool:
        return self._flight is not None and self._flight.over

    def next_due_s(self) -> float | None:
        return self.agent.next_due_s()

    def fileno(self) -> int:
        return self.router.link.fileno()

    def pump(self) -> None:
        self.agent._read(self.router, 0.0)

    def due(self) -> int | None:
        return self.agent._due_step()

    def housekeep(self) -> None:
        self.agent._housekeep(self.router)
        self._poll_arming()  # resends the arm command after a timeout even if no step comes

    def begin(self, t_ms: int) -> StepNeed | None:
        agent, t_us = self.agent, t_ms * 1000
        if self._flight is None:
            agent.take_sample(t_us)
            start_t_us = self.start.switch_t_us
            if t_us < start_t_us:
                flags = StateFlags.ARMED | StateFlags.OFFBOARD if self._armed else StateFlags.NONE
                agent._publish(self.channel, t_ms, None, flags)
                return agent._step_need(self.channel, t_us, exact=False)
            # The first step at or after the start (in real time a tick rarely falls on it exactly).
            if not self._armed:
                raise _FlightEnded(
                    "failed",
                    f"{agent.name} was not armed by the start at t={start_t_us / 1e6:.2f} s"
                    f"{agent._autopilot_words()}",
                )
            self._flight = _Flight(self)
        return self._flight.begin(t_ms)

    def finish(self, t_ms: int) -> None:
        if self._flight is not None:
            self._flight.finish(t_ms)
            return
        agent = self.agent
        if agent.lockstep:
            agent._check_neighbours_reached(self.channel, t_ms * 1000)
        agent._send_ground_setpoint(self.router, t_ms)
        if self._streaming_since_ms is None:
            self._streaming_since_ms = t_ms
        if not self._in_offboard:
            self._switch_to_offboard(t_ms)
            return
        if self._arming is None and not self._armed:
            self._arming = PendingCommand(self.router, *arm_command())
        self._poll_arming()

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
                raise _FlightEnded("failed", f"{error}{self.agent._autopilot_words()}") from None
            if done:
                self._mode_pending, self._in_offboard = None, True

    def _poll_arming(self) -> None:
        """Armed once the vehicle has acknowledged; a refusal ends the loop with the autopilot's words."""
        if self._arming is None:
            return
        try:
            done = self._arming.poll() is not None
        except CommandError as error:
            raise _FlightEnded("failed", f"{error}{self.agent._autopilot_words()}") from None
        if done:
            self._arming, self._armed = None, True
            self.heartbeats_at_arm = self.router.status.heartbeats


class _Flight:
    """The formation flight's steps, from the start step to the touchdown step.

    Each step: adopt the epoch due (with an obstacle plan the epochs come at the steps the
    program fixes, offsets follow the phase, and a vehicle leading a team other than the swarm
    leader's tracks that team's planned path), look for unmapped obstacles, publish the state
    (:meth:`begin`); then, with the neighbours' states of the step, control and answer the vehicle
    (:meth:`finish`). An unmapped obstacle across the flight brings a hold epoch
    (:mod:`gcs.flight.replan`): the swarm holds, then flies on with the re-planned program, or descends
    and lands (``_FlightEnded`` with status ``held``).
    """

    def __init__(self, steps: _Steps) -> None:
        agent, config, program, epoch = steps.agent, steps.config, steps.program, steps.start
        self._agent, self._router, self._channel, self._config = agent, steps.router, steps.channel, config
        self._program, self._epoch = program, epoch
        self._yaw_rad = float(agent._euler[2])
        self._flags = StateFlags.ARMED | StateFlags.OFFBOARD
        self._max_thrust_n = config.thrust.max_thrust_n / agent.mission.safety.max_thrust_fraction
        self._hops = leader_hops_of(epoch)
        self._watch = ObstacleWatch(program)
        self._coming: tuple[FormationEpoch, bool] | None = None  # the hold epoch announced, and by us?
        self._hold: Hold | None = None
        self._linked: FormationEpoch | None = None
        # What begin() fixed for its step, for finish().
        self._moving: MovingOffsets | None = None
        self._offsets: dict[int, tuple[float, float, float]] = {}
        self._reference: ReferenceSample | None = None
        self._profile = steps.profile
        self._angle_boost = agent.prepared is not None and agent.prepared.angle_boost
        self._heartbeats_at_arm = steps.heartbeats_at_arm
        self.over = False

    def _out_of_formation(self) -> tuple[str, StateFlags] | None:
        """Why the vehicle is no longer flying our setpoints, and the flags saying so, or None.

        Only heartbeats that came after the arm command's ACK count: one sent before it still
        shows the vehicle disarmed.
        """
        status, profile, name = self._router.status, self._profile, self._agent.name
        if status.heartbeats <= self._heartbeats_at_arm:
            return None
        words = self._agent._autopilot_words()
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
        agent.take_sample(t_us)
        out = self._out_of_formation()
        if out is not None:
            reason, flags = out
            # Tell the neighbours at once (a state without OFFBOARD), then stop streaming.
            agent._publish(channel, t_ms, self._epoch, flags)
            raise _FlightEnded("out", reason, (agent.sysid,))
        hold = self._hold
        if hold is not None and hold.replanned is not None and t_us >= hold.resume_t_us:
            self._program, self._hold = hold.replanned, None
            self._adopt(self._program.epoch(self._program.first_epoch))
            self._watch = ObstacleWatch(self._program)
        if self._hold is None and self._coming is not None and t_us >= self._coming[0].switch_t_us:
            announced, detected = self._coming
            self._adopt(announced)
            self._hold = agent._begin_hold(self._program, announced, t_us, detected=detected)
            self._coming = None
        hold, program = self._hold, self._program
        if hold is None:
            newer = agent._epoch_due(channel, program, self._epoch, t_us)
            if newer is not None:
                self._adopt(newer)
            if t_us >= program.flight.touchdown_t_us:
                self.over = True
                return None
        elif t_us >= hold.land_t_us:
            raise _FlightEnded("held", hold.reason, hold=hold)
        epoch = self._epoch
        if epoch is not self._linked:  # a new epoch: its neighbours (the edge list is the swarm's)
            self._linked = epoch
            neighbours_of = {j for i, j in epoch.edges if i == agent.sysid}
            if neighbours_of != channel.neighbours:
                channel.set_neighbours(neighbours_of)
        if hold is None:
            is_leader = epoch.leader_of_team.get(epoch.team_of[agent.sysid]) == agent.sysid
            self._moving = program.offsets_at(epoch.epoch, t_us)
            self._offsets = epoch.offsets_enu_m if self._moving is None else self._moving.offsets_m
            self._reference = program.reference_of(agent.sysid, is_leader, t_us)
            if self._coming is None:
                sighting = self._watch.look(agent._pos_enu, t_us, self._offsets)
                if sighting is not None and sighting.blocks:
                    cause = f"hold: {agent.name}: {sighting.describe(self._watch.margin_m)}"
                    self._coming = (hold_epoch(program, t_us, cause), True)
                    channel.publish_epoch(self._coming[0])
        else:
            self._moving, self._offsets, self._reference = None, hold.offsets_m, hold.reference_at(t_us)
        airborne = StateFlags.AIRBORNE if agent._pos_enu[2] > 0.2 else StateFlags.NONE
        holding = StateFlags.HOLDING if hold is not None or self._coming is not None else StateFlags.NONE
        agent._publish(channel, t_ms, epoch, self._flags | airborne | holding)
        return agent._step_need(channel, t_us, exact=True)

    def _adopt(self, epoch: FormationEpoch) -> None:
        self._epoch, self._hops = epoch, leader_hops_of(epoch)

    def finish(self, t_ms: int) -> None:
        agent, t_us, hops = self._agent, t_ms * 1000, self._hops
        own = agent.sysid
        states = agent._neighbour_states(self._channel, t_us)
        left = sorted(
            j
            for j, s in states.items()
            if not int(s.flags) & _OFFBOARD_BIT and s.t_us >= self._program.flight.start_t_us
        )
        if left:
            raise _FlightEnded(
                "neighbour_lost", f"{agent.name}: neighbours {left} left the formation; landing", tuple(left)
            )
        if (
            self._hold is None
            and self._coming is None
            and any(
                int(s.flags) & _HOLDING_BIT and s.t_us >= self._program.flight.start_t_us
                for s in states.values()
            )
        ):
            self._coming = (agent._hold_epoch_announced(self._channel, self._program, t_us), False)
        output = control_step(
            agent._pos_enu,
            agent._vel_enu,
            self._offsets[own],
            [
                _neighbour_input(s, self._offsets, self._moving, own, hops[s.sysid] < hops[own], t_us=t_us)
                for _, s in sorted(states.items())
            ],
            self._reference,
            config=self._config,
            yaw_setpoint_rad=self._yaw_rad,
            hops_to_leader=hops[own],
        )
        agent._acc_feed = output.feed_forward_enu_mps2
        agent._thrust_n = output.thrust_n
        euler = output.euler_rad.tolist()
        q = quaternion_ned_from_paper_floats(*euler)
        thrust = float(normalised_thrust(output.thrust_n, self._max_thrust_n))
        if self._angle_boost:
            thrust *= self._profile.thrust_factor(True, euler[0], euler[1])
        agent._send_setpoint(self._router, t_ms, q, thrust)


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
