"""What the GCS knows of one vehicle, in the mission frame and on the swarm clock.

The vehicle's router hands its telemetry here; the agent reads a vehicle state that no longer
depends on which autopilot sent it:

- **frame**: LOCAL_POSITION_NED is relative to the vehicle's own EKF origin (GPS_GLOBAL_ORIGIN);
  the view adds that origin's position in the mission frame (:meth:`VehicleView.anchor`), so
  every vehicle's position is in the one Earth-anchored mission frame. The built-in SITL's local
  frame is the mission frame already (offset zero, exactly).
- **clock**: each sample's ``time_boot_ms`` is mapped onto the swarm clock by the vehicle's
  :class:`~gcs.core.clock_sync.ClockSync`, fed with the samples' arrival times; with a shared
  clock (the built-in SITL in lockstep) the stamp *is* swarm time.
- **readiness and reasons**: the pre-arm health bit of SYS_STATUS, the EKF origin, the home, the
  global position, and the autopilot's recent STATUSTEXTs, which error messages quote.
- **plausibility**: a sample that cannot be true (:mod:`gcs.core.plausibility`: not finite, out of
  the plausible box, faster than a multirotor flies, a jump, an attitude out of range, a stamp
  running backwards without a confirmed reboot), or that comes from another component than the
  autopilot, is dropped before anything reads it: the view keeps its last good sample, counts the
  drop by kind in :attr:`VehicleView.drops`, and keeps the reason in :attr:`VehicleView.last_drop`;
  :attr:`VehicleView.implausible` is the reason while the newest position sample was dropped (None
  once one is taken again), for the agent to decide whether it can fly on. Messages from other
  system ids on the link never reach the view (the router ignores them and counts them in
  ``router.status.foreign_messages``; :attr:`VehicleView.drops` includes them as ``foreign
  system``).
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs.core.clock_sync import ClockSync
from gcs.core.plausibility import (
    WORLD_BOUNDS,
    Bounds,
    Problem,
    StampGuard,
    attitude_problem,
    jump_problem,
    position_problem,
    stamp_problem,
)
from gcs.vehicle.router import Router
from protocols.codec import StandingPosition
from protocols.frames import (
    GeoPoint,
    enu_from_ned_floats,
    euler_paper_from_ned_floats,
    geodetic_from_local_ned,
    local_ned_from_geodetic,
)
from protocols.mavlink_dialect import mavlink
from protocols.mission import Mission

Vector3 = tuple[float, float, float]
_PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
_POS_HORIZ_ABS = mavlink.EKF_POS_HORIZ_ABS  # == ESTIMATOR_POS_HORIZ_ABS
_TEXTS_KEPT = 32
# A sample older than this is not extrapolated further: a quarter second at 1 m/s is 0.25 m.
MAX_EXTRAPOLATION_US = 250_000
# Altitudes (m, WGS84/AMSL) a place on Earth can have, with room: below the Dead Sea to the stratosphere.
_ALTITUDE_RANGE_M = (-1_000.0, 50_000.0)


def wall_minus_monotonic_us() -> int:
    """Wall clock minus the monotonic clock, microseconds: how tlog stamps (wall clock) and the
    real-time swarm clock (monotonic, scaled) relate for the metrics."""
    return (time.time_ns() - time.monotonic_ns()) // 1000


def mission_origin(mission: Mission, leader_stand: StandingPosition | None) -> GeoPoint | None:
    """The mission frame's WGS84 origin: the mission's ``frame.origin``, else where the first
    leader stands minus its start position, so that the leader stands exactly on its start (one
    rule for every agent and the supervisor); None while that is not known yet."""
    setting = mission.frame.origin
    if setting is not None:
        return GeoPoint(setting.lat_deg, setting.lon_deg, setting.alt_m)
    if leader_stand is None:
        return None
    stand = GeoPoint(leader_stand.lat_deg, leader_stand.lon_deg, leader_stand.alt_m)
    x, y, z = mission.vehicle(mission.leader_ids()[0]).initial_position_m
    lat, lon, alt = geodetic_from_local_ned([-y, -x, z], stand).tolist()
    return GeoPoint(lat, lon, alt)


def swarm_clock_us(speed_up: float = 1.0) -> Callable[[], int]:
    """The GCS's swarm clock in real time: monotonic microseconds, scaled by the mission's speed-up.

    A monotonic clock is shared by every process of one machine (agents in processes agree on it);
    the speed-up lets a simulator that runs faster than real time (its own ``--speedup``) be flown
    at its pace.
    """
    if speed_up == 1.0:
        return lambda: time.monotonic_ns() // 1000
    return lambda: int(time.monotonic_ns() * speed_up) // 1000


def plausible_bounds(mission: Mission) -> Bounds:
    """Where a vehicle of ``mission`` can plausibly be (mission frame): its geofence, else the box of
    its starts and its path, widened by :data:`gcs.core.plausibility.PLAUSIBLE_MARGIN_M`."""
    fence = mission.safety.geofence
    if fence is not None:
        return Bounds.around([fence.min_m, fence.max_m])
    return Bounds.around([v.initial_position_m for v in mission.vehicles] + mission.reference.points_m())


@dataclass(frozen=True)
class Drop:
    """A message the view dropped: what it was, its stamp (None for unstamped messages) and why."""

    msg_type: str
    stamp_ms: int | None
    problem: Problem

    @property
    def reason(self) -> str:
        """One sentence fragment: ``LOCAL_POSITION_NED at 48220 ms: position x is nan``."""
        at = "" if self.stamp_ms is None else f" at {self.stamp_ms} ms"
        return f"{self.msg_type}{at}: {self.problem.detail}"


@dataclass(frozen=True)
class StatusText:
    """One STATUSTEXT the vehicle sent: its number in arrival order, MAV_SEVERITY and its text."""

    seq: int
    severity: int
    text: str


class VehicleView:
    """One vehicle's state in the mission frame on the swarm clock (see the module docstring).

    Args:
        router: the vehicle's router; the view registers its handlers there.
        clock_us: the swarm clock, read when a sample arrives; None when the vehicle's stamps are
            swarm time (the built-in SITL in lockstep).
        bounds: where the vehicle can plausibly be once anchored, mission frame
            (:func:`plausible_bounds`); before anchoring, and by default, the world's extent.
    """

    def __init__(
        self, router: Router, clock_us: Callable[[], int] | None, *, bounds: Bounds = WORLD_BOUNDS
    ) -> None:
        self._clock_us = clock_us
        self.clock = ClockSync() if clock_us is not None else None
        self._router_status = router.status
        self._component = router.target_component
        self.bounds = bounds
        self._drops: collections.Counter[str] = collections.Counter()  # dropped messages by kind
        self._local_pos: Vector3 | None = None  # the last accepted position in the vehicle's frame
        self.last_drop: Drop | None = None
        self.implausible: str | None = None  # why the newest position sample was dropped, if it was
        self.reboots = 0  # reboots seen (a stream's clock restarted, REBOOT_SAMPLES agreeing)
        self._position_stamps = StampGuard()
        self._attitude_stamps = StampGuard()
        self.pos_enu: Vector3 = (0.0, 0.0, 0.0)  # mission frame, at sample_t_us
        self.vel_enu: Vector3 = (0.0, 0.0, 0.0)
        self.euler: Vector3 = (0.0, 0.0, 0.0)  # paper Euler angles
        self.stamp_ms: int | None = None  # newest LOCAL_POSITION_NED stamp (the vehicle's clock)
        self.sample_t_us: int | None = None  # its swarm time
        self.arrival_us: int | None = None  # when it arrived, on the swarm clock (None: no clock)
        self.samples = 0  # LOCAL_POSITION_NED messages taken
        self._offset: Vector3 | None = None  # the vehicle's local frame origin in the mission frame
        self.ekf_origin: GeoPoint | None = None
        self.home: GeoPoint | None = None
        self.global_position: GeoPoint | None = None
        self.prearm_ok: bool | None = None  # None: the autopilot does not report the bit
        self.estimator_flags: int | None = None  # EKF_STATUS_REPORT / ESTIMATOR_STATUS flags
        self.texts: collections.deque[StatusText] = collections.deque(maxlen=_TEXTS_KEPT)
        self._texts_seen = 0
        router.on("LOCAL_POSITION_NED", self._on_local_position)
        router.on("ATTITUDE", self._on_attitude)
        router.on("GLOBAL_POSITION_INT", self._on_global_position)
        router.on("GPS_GLOBAL_ORIGIN", self._on_origin)
        router.on("HOME_POSITION", self._on_home)
        router.on("SYS_STATUS", self._on_sys_status)
        router.on("STATUSTEXT", self._on_statustext)
        router.on("EKF_STATUS_REPORT", self._on_estimator)
        router.on("ESTIMATOR_STATUS", self._on_estimator)

    # --- the frame ------------------------------------------------------------------------------

    def anchor(self, offset_enu_m: Vector3) -> None:
        """Fix where the vehicle's local frame origin is in the mission frame (ENU metres).

        The newest sample is placed in the mission frame at once: whoever anchors reads the
        position next (the start check), and waiting for the next sample instead lost a race
        with a slow stream on a loaded host (the vehicle read as standing at its EKF origin).
        """
        self._offset = offset_enu_m
        if self._local_pos is not None:
            self.pos_enu = self._placed(self._local_pos)

    def _placed(self, local: Vector3) -> Vector3:
        """A position of the vehicle's own frame in the mission frame (itself until anchored)."""
        offset = self._offset
        if offset is None or offset == (0.0, 0.0, 0.0):
            return local
        return (local[0] + offset[0], local[1] + offset[1], local[2] + offset[2])

    @property
    def anchored(self) -> bool:
        """True once the local frame's place in the mission frame is known."""
        return self._offset is not None

    def anchor_on(self, mission_origin: GeoPoint) -> Vector3:
        """Anchor the local frame by the EKF origin's position around the mission origin; returns it.

        Raises:
            ValueError: the vehicle has not sent its EKF origin yet.
        """
        if self.ekf_origin is None:
            raise ValueError("no EKF origin (GPS_GLOBAL_ORIGIN) yet")
        north, east, down = local_ned_from_geodetic(
            [self.ekf_origin.lat_deg, self.ekf_origin.lon_deg, self.ekf_origin.alt_m], mission_origin
        ).tolist()
        offset = (east, north, -down)
        self.anchor(offset)
        return offset

    # --- telemetry ------------------------------------------------------------------------------

    def _drop(self, message: mavlink.MAVLink_message, stamp_ms: int | None, problem: Problem) -> Drop:
        self._drops[problem.kind] += 1
        self.last_drop = Drop(message.get_type(), stamp_ms, problem)
        return self.last_drop

    def _foreign(self, message: mavlink.MAVLink_message) -> bool:
        """Dropped as not the autopilot's: another component of the vehicle's system id."""
        if message.get_srcComponent() == self._component:
            return False
        component = message.get_srcComponent()
        self._drop(
            message, None, Problem("foreign component", f"sent by component {component}, not the autopilot")
        )
        return True

    def _on_local_position(self, message: mavlink.MAVLink_message) -> None:
        if self._foreign(message):
            return
        stamp_ms = int(message.time_boot_ms)
        local = enu_from_ned_floats(message.x, message.y, message.z)
        vel = enu_from_ned_floats(message.vx, message.vy, message.vz)
        pos = self._placed(local)
        arrival_us = None if self._clock_us is None else self._clock_us()
        problem = self._position_problem(stamp_ms, arrival_us, local, pos, vel)
        if problem is not None:
            drop = self._drop(message, stamp_ms, problem)
            self.implausible = drop.reason
            return
        self._position_stamps.commit(stamp_ms, arrival_us)
        self.arrival_us = arrival_us
        self.implausible = None
        self._local_pos = local
        self.pos_enu = pos
        self.vel_enu = vel
        self.stamp_ms = stamp_ms
        self.samples += 1
        clock = self.clock
        if clock is None or arrival_us is None:
            self.sample_t_us = stamp_ms * 1000
        else:
            clock.update(stamp_ms * 1000, arrival_us)
            self.sample_t_us = clock.to_swarm_us(stamp_ms * 1000)

    def _position_problem(
        self, stamp_ms: int, arrival_us: int | None, local: Vector3, pos: Vector3, vel: Vector3
    ) -> Problem | None:
        """What is wrong with a position sample (:mod:`gcs.core.plausibility`), None when nothing:
        ``local`` in the vehicle's own frame (jumps are judged there, so anchoring is not one),
        ``pos`` in the mission frame once anchored (the bounds are judged there)."""
        problem = position_problem(pos, vel, self.bounds if self.anchored else WORLD_BOUNDS)
        if problem is not None:
            return problem
        stamps = self._position_stamps
        verdict = stamps.judge(stamp_ms, arrival_us)
        refused = stamp_problem("LOCAL_POSITION_NED", verdict, stamp_ms, stamps.last_ms)
        if refused is not None:
            return refused
        if verdict == "reboot":
            self.reboots += 1
            if self.clock is not None:
                self.clock = ClockSync()  # a new boot: the old offset says nothing any more
            return None
        if self.stamp_ms is None or self._local_pos is None:
            return None
        return jump_problem(local, self._local_pos, (stamp_ms - self.stamp_ms) * 1e-3)

    def _on_attitude(self, message: mavlink.MAVLink_message) -> None:
        if self._foreign(message):
            return
        stamp_ms = int(message.time_boot_ms)
        problem = attitude_problem(message.roll, message.pitch, message.yaw)
        arrival_us = None if self._clock_us is None else self._clock_us()
        if problem is None:
            stamps = self._attitude_stamps
            verdict = stamps.judge(stamp_ms, arrival_us)
            problem = stamp_problem("ATTITUDE", verdict, stamp_ms, stamps.last_ms)
        if problem is not None:
            self._drop(message, stamp_ms, problem)
            return
        self._attitude_stamps.commit(stamp_ms, arrival_us)
        self.euler = euler_paper_from_ned_floats(message.roll, message.pitch, message.yaw)

    def _geo_point(
        self, message: mavlink.MAVLink_message, lat_e7: int, lon_e7: int, alt_mm: int
    ) -> GeoPoint | None:
        """A WGS84 point from MAVLink's integers, or None (dropped and counted) when it is not one."""
        if self._foreign(message):
            return None
        lat, lon, alt = lat_e7 * 1e-7, lon_e7 * 1e-7, alt_mm * 1e-3
        if abs(lat) > 90.0 or abs(lon) > 180.0 or not _ALTITUDE_RANGE_M[0] <= alt <= _ALTITUDE_RANGE_M[1]:
            self._drop(
                message,
                None,
                Problem("bad coordinates", f"({lat:.7f}, {lon:.7f}, {alt:.3f} m) is not a place"),
            )
            return None
        return GeoPoint(lat, lon, alt)

    def _on_global_position(self, message: mavlink.MAVLink_message) -> None:
        point = self._geo_point(message, message.lat, message.lon, message.alt)
        if point is not None:
            self.global_position = point

    def _on_origin(self, message: mavlink.MAVLink_message) -> None:
        point = self._geo_point(message, message.latitude, message.longitude, message.altitude)
        if point is not None:
            self.ekf_origin = point

    def _on_home(self, message: mavlink.MAVLink_message) -> None:
        point = self._geo_point(message, message.latitude, message.longitude, message.altitude)
        if point is not None:
            self.home = point

    @property
    def drops(self) -> collections.Counter[str]:
        """Every message dropped, by kind: the view's own drops (:class:`gcs.core.plausibility.Problem`
        kinds) and, as ``foreign system``, the messages from other system ids that the router ignored."""
        counts = collections.Counter(self._drops)
        foreign = self._router_status.foreign_messages
        if foreign:
            counts["foreign system"] = foreign
        return counts

    def _on_sys_status(self, message: mavlink.MAVLink_message) -> None:
        if message.onboard_control_sensors_present & _PREARM:
            self.prearm_ok = bool(message.onboard_control_sensors_health & _PREARM)

    def _on_estimator(self, message: mavlink.MAVLink_message) -> None:
        self.estimator_flags = int(message.flags)

    @property
    def absolute_position(self) -> bool:
        """The estimator reports an absolute horizontal position (flag 16 of either message)."""
        return self.estimator_flags is not None and bool(self.estimator_flags & _POS_HORIZ_ABS)

    def _on_statustext(self, message: mavlink.MAVLink_message) -> None:
        text = message.text
        if isinstance(text, bytes):
            text = text.decode("utf-8", errors="replace")
        self.texts.append(StatusText(self._texts_seen, int(message.severity), text.rstrip("\0").strip()))
        self._texts_seen += 1

    # --- reading --------------------------------------------------------------------------------

    def position_at(self, t_us: int) -> Vector3:
        """The position extrapolated by the velocity to swarm time ``t_us`` (at most 0.25 s ahead)."""
        sample_t_us = self.sample_t_us
        if sample_t_us is None or t_us == sample_t_us:
            return self.pos_enu
        dt_s = min(max(t_us - sample_t_us, 0), MAX_EXTRAPOLATION_US) * 1e-6
        p, v = self.pos_enu, self.vel_enu
        return (p[0] + v[0] * dt_s, p[1] + v[1] * dt_s, p[2] + v[2] * dt_s)

    def sample_age_us(self, t_us: int) -> int | None:
        """How old the newest position sample is at swarm time ``t_us`` (None: no sample yet)."""
        return None if self.sample_t_us is None else t_us - self.sample_t_us

    def silence_us(self, t_us: int) -> int | None:
        """How long before swarm time ``t_us`` the newest good position sample arrived (None: none
        yet); its stamp's age without a clock. Arrival, not the stamp: an autopilot whose clock runs
        slow (ArduPilot's SITL on a loaded host) sends on time while its mapped stamps fall behind
        until the clock fit catches up, and was once taken for 0.41 s silent with no gap over 22 ms
        in its log."""
        if self.arrival_us is None:
            return self.sample_age_us(t_us)
        return t_us - self.arrival_us

    def reasons(self, *prefixes: str, since: int = 0, max_severity: int | None = None) -> list[str]:
        """The recent STATUSTEXTs numbered ``since`` or later that start with one of ``prefixes``
        (any, when none is given) and are at least as severe as ``max_severity`` (MAV_SEVERITY:
        lower is worse), oldest first, each once."""
        seen: list[str] = []
        for t in self.texts:
            if t.seq < since or (max_severity is not None and t.severity > max_severity):
                continue
            if (not prefixes or t.text.startswith(prefixes)) and t.text not in seen:
                seen.append(t.text)
        return seen

    def text_mark(self) -> int:
        """The number the next STATUSTEXT will get (a mark for :meth:`reasons`' ``since``)."""
        return self._texts_seen

    def distance_to(self, point_enu_m: Vector3) -> float:
        """Distance (m) of the newest position from a mission-frame point."""
        return float(np.linalg.norm(np.subtract(self.pos_enu, point_enu_m)))
