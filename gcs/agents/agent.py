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

A neighbour that is lost (silent for ``safety.vehicle_loss_s``, out of the formation, or its agent
gone: :mod:`gcs.agents.loss_watch`) makes the swarm elect, repair and fly on
(``safety.on_vehicle_loss: continue``, :mod:`gcs.flight.loss`) or land (``land``). A lost own link
or a stop request (Ctrl-C) ends the flight with LAND, and the outcome says why. A vehicle
that leaves the offboard mode (a pilot, the autopilot's failsafe), disarms, or reports a failsafe
is out of the formation at the next step: the agent stops streaming to it (it is no longer ours
to land) and tells its neighbours with a state without the OFFBOARD flag; so does an agent whose
vehicle's telemetry stopped for ``safety.vehicle_loss_s`` (real time), with LINK_LOST.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from gcs.agents.neighbours import ChannelConfig, NeighbourChannel, StepTimeoutError
from gcs.agents.step_driver import StepNeed, step_driver
from gcs.agents.steps import FlightEnded, GroundSteps
from gcs.flight.hold import Hold
from gcs.flight.plan import (
    control_config,
)
from gcs.flight.program import FlightProgram
from gcs.flight.replan import replan
from gcs.flight.switching import check_epoch_topology, mission_plan
from gcs.results.logs import TlogWriter, tlog_path
from gcs.vehicle.link import LinkClosedError, Received, VehicleLink, link_signing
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
from gcs.vehicle.router import CommandError, LinkTimeoutError, Router
from gcs.vehicle.view import VehicleView, mission_origin, plausible_bounds, swarm_clock_us
from protocols.codec import FormationEpoch, NeighbourState, Role, StandingPosition, StateFlags
from protocols.errors import UserError
from protocols.frames import (
    GeoPoint,
)
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import GCS_HEARTBEAT_PERIOD_S, CopterMode
from protocols.mission import Mission

# SET_ATTITUDE_TARGET type_mask: attitude and thrust given, body rates ignored (bits 0-2).
_ATTITUDE_AND_THRUST = 0b0000_0111
# Thrust only (attitude bit 7 set too): on the ground the autopilot keeps a level attitude at its
# own heading, so no motor spins to turn the vehicle towards a heading we guessed.
_THRUST_ONLY = _ATTITUDE_AND_THRUST | 0b1000_0000
_UNUSED_Q = (1.0, 0.0, 0.0, 0.0)
_PRESENCE_PERIOD_MS = 1000  # simulated time between "preflight done" states before the start
_FIRST_HEARTBEAT_SLICE_S = 0.25  # how often the wait for the first heartbeat looks for a stop request
_DISARM_WAIT_S = 90.0  # LAND from 10 m at 0.5 m/s, paced in real time, plus margin
LOCKSTEP_SILENCE_FACTOR = 5
"""In a lockstep flight, the wall-clock silence after which the own link is lost, in link-loss
timeouts (10 s by default): the simulated-time rule finds a silent vehicle first whenever its
neighbours fly on; this bounds a simulator that has stopped for everyone."""


@dataclass(frozen=True)
class AgentOutcome:
    """How an agent's flight ended.

    Attributes:
        sysid: the vehicle.
        status: ``landed`` (mission flown), ``aborted`` (stop requested, landed), ``neighbour_lost``
            (landed because a neighbour was lost, under ``safety.on_vehicle_loss: land``),
            ``link_lost`` (own vehicle silent), ``lost`` (the swarm declared this vehicle lost and
            flew on without it: landed), ``out`` (the vehicle left the offboard mode, disarmed or reported a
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
        taps: who else sees the vehicle's link (MAVLink forwarding, the service's live view): each
            is attached to the link once it is open and then handed every message the tlog gets.
    """

    connection: str
    channel: ChannelConfig
    run_dir: Path | None = None
    preflight_timeout_s: float = 20.0
    say: Callable[[str], None] | None = None
    taps: tuple[VehicleTap, ...] = ()


class VehicleTap(Protocol):
    """What an agent's link hands its messages to besides the tlog (see ``AgentSettings.taps``).

    Both calls run on the thread that reads the link (the step driver's): they must not block.
    """

    def attach(self, sysid: int, link: VehicleLink) -> None:
        """The vehicle's link is open (a tap that passes commands on sends them through it)."""

    def received(self, sysid: int, message: Received) -> None:
        """A message the vehicle sent, as the tlog writes it."""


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
        # The vehicle's state fixed for the current step (take_sample), mission frame.
        self.pos_enu: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.vel_enu: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.acc_feed: tuple[float, float, float] = (0.0, 0.0, 0.0)  # for the neighbours' feed-forward
        self.thrust_n = 0.0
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
            link = VehicleLink(
                self.settings.connection,
                name=self.name,
                sink=self._log_message,
                sent=self._log_sent,
                signing=link_signing(self.mission, self.sysid),
                say=self._say,
            )
            for tap in self.settings.taps:
                tap.attach(self.sysid, link)
            try:
                router = Router(link, self.sysid, link_loss_timeout_s=self.mission.safety.link_loss_timeout_s)
                self.view = VehicleView(router, self.swarm_clock_us, bounds=plausible_bounds(self.mission))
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

    def _log_sent(self, frame: bytes) -> None:
        if self._log is not None:
            self._log.write_sent(frame)

    def _log_message(self, message: mavlink.MAVLink_message) -> None:
        if message.get_srcSystem() != self.sysid:
            return
        if self._log is not None:
            self._log.write(message)
        for tap in self.settings.taps:
            tap.received(self.sysid, message)

    def _connected(self, router: Router, channel: NeighbourChannel) -> Prepared:
        """Wait for the first heartbeat, then preflight; a TCP connection the vehicle closes meanwhile
        (ArduPilot's SITL does so once while it boots) is opened again and preflight starts over.

        The wait is in slices, so that a stop request ends it at once: a supervisor that gives up
        on another vehicle's preflight (a group mate's refused connection) waited out this one's
        whole preflight timeout, a minute, while the simulator sent nothing.

        Raises:
            UserError: no heartbeat within the preflight timeout.
            PreflightError: see :meth:`_preflight`.
            FlightEnded: ``aborted``, a stop was requested.
        """
        link, timeout_s = router.link, self.settings.preflight_timeout_s
        deadline_s = self.clock_s() + timeout_s
        while True:
            try:
                seen = router.status.heartbeats  # one must come on this connection (it may be reopened)
                while router.status.heartbeats == seen:
                    if self.stop.is_set():
                        raise FlightEnded("aborted", f"{self.name}: stopped before its first heartbeat")
                    remaining_s = deadline_s - self.clock_s()
                    if remaining_s <= 0.0:
                        raise LinkTimeoutError(f"{self.name}: no heartbeat within {timeout_s:g} s")
                    with contextlib.suppress(LinkTimeoutError):
                        router.wait_heartbeat(min(remaining_s, _FIRST_HEARTBEAT_SLICE_S))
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
        except FlightEnded as ended:
            return AgentOutcome(self.sysid, "failed", f"preflight of {self.name} failed: {ended.reason}")
        try:
            program = FlightProgram.build(self.mission, self._plan, epoch.switch_t_us)
            step_driver().run(GroundSteps(self, router, channel, config=config, program=program, start=epoch))
        except FlightEnded as ended:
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
                self.sysid, "failed", f"{self.name}: {error}{self.autopilot_words()}", (), landed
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

    def silence_cause(self) -> str:
        """Why no position came: its samples were dropped as implausible (with the view's reason),
        or nothing came at all."""
        implausible = None if self.view is None else self.view.implausible
        return (
            "link lost" if implausible is None else f"its telemetry was dropped as implausible: {implausible}"
        )

    def autopilot_words(self, *, since: int | None = None) -> str:
        """The autopilot's own words for an error message: its latest arming and pre-arm reasons
        ("Arm: …", "PreArm: …"), or with ``since`` (a :meth:`text_mark`) every warning or worse
        it sent from then on (a failsafe's "GCS Failsafe", "Battery failsafe", …)."""
        view = self.view
        if view is None:
            return ""
        if since is None:
            texts = view.reasons("Arm:", "PreArm:")
        else:
            texts = view.reasons(since=since, max_severity=mavlink.MAV_SEVERITY_WARNING)
        return f' (the autopilot said: "{"; ".join(texts[-3:])}")' if texts else ""

    def text_mark(self) -> int:
        """A mark of the vehicle's STATUSTEXTs so far (for :meth:`autopilot_words`' ``since``)."""
        return self.view.text_mark() if self.view is not None else 0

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

        The mission frame's origin is the mission's ``frame.origin``, else where the first leader
        stands (its GLOBAL_POSITION_INT at preflight, announced by its agent on the channel) minus
        its start position: every agent derives the same origin from it. The built-in SITL's local
        frame is the mission frame.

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
        """The mission frame's geodetic origin (see :meth:`_anchor`), waiting for the leader's stand."""
        mission = self.mission
        leader = mission.leader_ids()[0]
        deadline_s = self.clock_s() + self.settings.preflight_timeout_s
        while (origin := mission_origin(mission, channel.stand_of(leader))) is None:
            self._publish_stand(channel)
            if self.clock_s() > deadline_s:
                raise PreflightError(
                    f"{self.name}: the leader (vehicle {leader}) did not announce where it stands within "
                    f"{self.settings.preflight_timeout_s:g} s, so the mission frame has no origin "
                    "(or give frame.origin in the mission)"
                )
            self._pump(router)
        return origin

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
        self.pos_enu = view.position_at(t_us)
        self.vel_enu = view.vel_enu
        self.euler = view.euler

    def now_ms(self) -> int | None:
        """The swarm clock's current step in milliseconds (None in lockstep before any telemetry)."""
        if self.swarm_clock_us is None:
            assert self.view is not None
            return self.view.stamp_ms
        now_us = self.swarm_clock_us()
        return (now_us - now_us % self.period_us) // 1000

    def read_vehicle(self, router: Router, timeout_s: float) -> None:
        """Read and dispatch what the vehicle sent, waiting up to ``timeout_s`` for it.

        Raises:
            FlightEnded: the vehicle closed the connection.
        """
        try:
            router.pump(timeout_s)
        except LinkClosedError as error:
            raise FlightEnded("link_lost", str(error), (self.sysid,)) from None

    def housekeep(self, router: Router, *, flying: bool = False) -> None:
        """End on a stop request or a silent vehicle; keep our heartbeat going.

        A lockstep flight (``flying``) judges its own link in simulated time
        (:meth:`gcs.agents.steps.FlightSteps.housekeep`); the wall clock only bounds a simulator
        that sends nobody anything, at :data:`LOCKSTEP_SILENCE_FACTOR` times the link-loss timeout,
        so that a simulator held up by the CPU for a few seconds is waited for.

        Raises:
            FlightEnded: stop requested, or nothing from the vehicle for the link-loss timeout.
        """
        if self.stop.is_set():
            raise FlightEnded("aborted", f"{self.name}: stop requested, landing")
        timeout_s = self._silence_limit_s(router, lockstep=flying and self.lockstep)
        if router.silence_s() > timeout_s:
            raise FlightEnded(
                "link_lost", f"{self.name} sent nothing for {timeout_s:g} s (link lost)", (self.sysid,)
            )
        now_s = self.clock_s()
        if now_s - self._last_heartbeat_sent_s >= GCS_HEARTBEAT_PERIOD_S:
            router.send_heartbeat()
            self._last_heartbeat_sent_s = now_s

    def _pump(self, router: Router) -> None:
        """Read and dispatch what the vehicle sent (waiting up to 50 ms), then :meth:`_housekeep`."""
        self.read_vehicle(router, 0.05)
        self.housekeep(router)

    def due_step(self) -> int | None:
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

    def step_need(self, channel: NeighbourChannel, t_us: int, *, exact: bool) -> StepNeed | None:
        """What step ``t_us`` waits for: the neighbours' states in lockstep, nothing in real time."""
        if not self.lockstep:
            return None
        return StepNeed(channel, t_us, exact, self.mission.safety.link_loss_timeout_s)

    def publish_state(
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
                pos_enu_m=self.pos_enu,
                vel_enu_mps=self.vel_enu,
                acc_enu_mps2=tuple(np.asarray(self.acc_feed, dtype=float).tolist()),
                euler_rad=self.euler,
                thrust_n=self.thrust_n,
                role=role,
                team=team,
                formation_epoch=epoch.epoch if epoch is not None else 0,
                flags=flags,
            )
        )

    def _is_initial_leader(self) -> bool:
        return self.sysid in self.mission.leader_ids()

    def send_setpoint(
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

    def send_ground_setpoint(self, router: Router, t_ms: int) -> None:
        """Zero thrust, attitude left to the autopilot: stay on the ground, motors stopped."""
        self.send_setpoint(router, t_ms, _UNUSED_Q, 0.0, _THRUST_ONLY)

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
                    raise FlightEnded("failed", f"{self.name} learnt of the start step too late")
                return epoch
            self._pump(router)
            t_ms = self.now_ms()
            if t_ms is not None and (
                self._published_ms < 0 or t_ms - self._published_ms >= _PRESENCE_PERIOD_MS
            ):
                self.take_sample(t_ms * 1000)
                self.publish_state(channel, t_ms, None, StateFlags.NONE)
                self._publish_stand(channel)
            if self.clock_s() > deadline_s:
                raise FlightEnded("failed", f"{self.name}: the supervisor never announced the start")

    def begin_hold(self, program: FlightProgram, hold: FormationEpoch, t_us: int, *, detected: bool) -> Hold:
        """Hold from the hold epoch's step; the re-plan after it is computed now, as everyone does."""
        is_leader = hold.leader_of_team.get(hold.team_of[self.sysid]) == self.sysid
        cause = hold.cause if detected else f"{self.name} held with the swarm ({hold.cause})"
        replanned = replan(program, hold, Hold.resume_step(program.mission, t_us))
        return Hold.begin(
            program.mission,
            t_us,
            pos_enu_m=self.pos_enu,
            offsets_m=hold.offsets_enu_m,
            reference=program.reference_of(self.sysid, is_leader, t_us),
            replanned=replanned if isinstance(replanned, FlightProgram) else f"no re-plan: {replanned}",
            cause=cause,
            detected=detected,
            heading_rad=program.formation_heading_at(t_us),
        )

    def hold_epoch_announced(
        self, channel: NeighbourChannel, program: FlightProgram, t_us: int
    ) -> FormationEpoch:
        """The hold epoch a holding neighbour's vehicle announced (waiting for it), checked.

        Raises:
            FlightEnded: it did not come within the link-loss timeout, or it takes effect at a
                step already past, or its graph leaves a vehicle without a leader.
        """
        number = program.next_free_epoch
        timeout_s = self.mission.safety.link_loss_timeout_s
        if channel.wait_for_epoch(number, timeout_s) is None or (hold := channel.epoch(number)) is None:
            raise FlightEnded("failed", f"{self.name}: a neighbour holds but hold epoch {number} never came")
        if hold.switch_t_us <= t_us:
            raise FlightEnded("failed", f"{self.name} learnt of hold epoch {number} after its step")
        try:
            check_epoch_topology(hold)
        except UserError as error:
            raise FlightEnded("failed", f"{self.name}: {error}") from None
        return hold

    def epoch_due(
        self, channel: NeighbourChannel, program: FlightProgram, epoch: FormationEpoch, t_us: int
    ) -> FormationEpoch | None:
        """The epoch to adopt at step ``t_us`` (its topology checked), or None to keep ``epoch``.

        Without a plan, whatever newer epoch the channel holds for this step. With a plan, the next
        epoch is due at the step this agent computed for it: wait for its announcement (the
        supervisor sends it ahead, so this rarely waits) and check that it is the expected one.

        Raises:
            FlightEnded: the announcement did not come in time, does not match the plan, or its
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
                raise FlightEnded(
                    "failed",
                    f"{self.name}: formation epoch {number} was not announced within {timeout_s:g} s",
                )
            newer = channel.epoch(number)
            expected = program.epoch(number)
            if newer is None or (newer.switch_t_us, newer.formation) != (
                expected.switch_t_us,
                expected.formation,
            ):
                raise FlightEnded(
                    "failed",
                    f"{self.name}: the announced epoch {number} does not match epoch {number} "
                    f"({expected.formation} at t={expected.switch_t_us / 1e6:.2f} s) of the plan computed "
                    "from the mission",
                )
        try:
            check_epoch_topology(newer)
        except UserError as error:
            raise FlightEnded("failed", f"{self.name}: {error}") from None
        return newer

    def neighbour_states(
        self, channel: NeighbourChannel, t_us: int, absent: frozenset[int] = frozenset()
    ) -> dict[int, NeighbourState]:
        """The neighbours' states for this step: of step k in lockstep, the fresh latest in real time;
        for the ``absent`` (lost, not yet repaired away, or suspects: :mod:`gcs.agents.loss_watch`)
        and for any neighbour whose state of step k did not come (the step was finished at its
        timeout, or the simulator moved on without it), the newest state they sent.

        Never waits and never ends the flight: the step driver finishes a step when its states are
        in, or at the timeout, and the loss watch judges who is missing at the next step.
        """
        states: dict[int, NeighbourState] = {}
        missing: set[int] = set(absent)
        if self.lockstep:
            try:
                states = channel.wait_for_step(t_us, 0.0)
            except StepTimeoutError as error:
                states, missing = dict(error.received), missing | error.missing
        else:
            # Real time: every neighbour's newest state, its age judged on the swarm clock (states
            # carry swarm time, and are extrapolated to the step by _neighbour_input); the ones
            # older than safety.neighbour_max_age_s only when nothing fresher is left.
            max_age_us = self.mission.safety.neighbour_max_age_s * 1e6
            stale = set()
            for sysid in sorted(channel.neighbours - absent):
                entry = channel.latest(sysid)
                if entry is not None and t_us - entry[0].t_us <= max_age_us:
                    states[sysid] = entry[0]
                else:
                    stale.add(sysid)
            if not states:
                missing |= stale
        for sysid in sorted(missing - set(states)):
            entry = channel.latest(sysid)
            if entry is not None:
                states[sysid] = entry[0]
        return states

    def own_silence_us(self, t_us: int) -> int | None:
        """How long the vehicle has sent no position by swarm time ``t_us`` (None: none yet)."""
        return self.view.silence_us(t_us) if self.view is not None else None

    def check_neighbours_reached(self, channel: NeighbourChannel, t_us: int) -> None:
        """Check that every neighbour has published a state of step ``t_us`` or later.

        On the ground the clock runs free until the vehicles arm, so a neighbour may skip the very
        step we wait for; "reached" rather than "published exactly" cannot deadlock on that. Never
        waits, like :meth:`_neighbour_states`.
        """
        try:
            channel.wait_for_step_reached(t_us, 0.0)
        except StepTimeoutError as error:
            raise self._neighbours_missing(error, f"did not reach t={t_us / 1e6:.2f} s") from None

    def _neighbours_missing(self, error: StepTimeoutError, what: str) -> FlightEnded:
        """The end of a lockstep flight whose neighbours' states of a step did not come in time."""
        missing = tuple(sorted(error.missing))
        timeout_s = self.mission.safety.link_loss_timeout_s
        return FlightEnded(
            "neighbour_lost",
            f"{self.name}: neighbours {list(missing)} {what} within {timeout_s:g} s; landing",
            missing,
        )

    @staticmethod
    def _silence_limit_s(router: Router, *, lockstep: bool) -> float:
        """The wall-clock silence after which the own link is lost: the link-loss timeout, or in
        lockstep :data:`LOCKSTEP_SILENCE_FACTOR` of them (the simulator may wait out its grace for
        another vehicle's GCS, sending nobody anything meanwhile)."""
        return router.link_loss_timeout_s * (LOCKSTEP_SILENCE_FACTOR if lockstep else 1)

    def _land(self, router: Router) -> bool:
        """Switch to LAND and wait (wall clock) for the vehicle to disarm; True once it has.

        In lockstep the wait survives the simulator's grace for a dead neighbour's GCS (up to half
        the lockstep silence limit): judged by the real-time link-loss timeout, a landing whose
        neighbours' agent process had been killed gave up as 'link lost' and never saw the disarm.
        """
        try:
            profile = self.prepared.profile if self.prepared is not None else None
            land_mode = profile.land_mode if profile is not None else int(CopterMode.LAND)
            params = profile.set_mode_params(land_mode) if profile is not None else (1.0, float(land_mode))
            router.command_long(mavlink.MAV_CMD_DO_SET_MODE, params)
            deadline_s = self.clock_s() + _DISARM_WAIT_S
            limit_s = self._silence_limit_s(router, lockstep=self.lockstep)
            while router.status.armed and self.clock_s() < deadline_s and router.silence_s() <= limit_s:
                router.pump(0.1)
        except (CommandError, LinkTimeoutError, LinkClosedError):
            return False
        return not router.status.armed
