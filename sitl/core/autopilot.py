"""The onboard autopilot's state machine: arming, modes, takeoff, landing, RTL and failsafes.

Per-vehicle flags are arrays, so the logic is a handful of vectorised operations; the rare
transitions (a failsafe, a touchdown) loop only over the vehicles they concern, to say so in an
event. :meth:`Autopilot.update` gives, every physics step and for every vehicle, the attitude and
thrust setpoint that the backstepping loop then tracks; the outer loop behind it (mode logic and
position hold) runs at ``outer_rate_hz`` and at the first step after any command (in offboard
flight, where a tick can only find a setpoint gone stale, the ticks before that could happen are
skipped, so the physics runs a whole control period per kernel call):

* armed in GUIDED and following fresh SET_ATTITUDE_TARGETs: the last setpoint (offboard);
* otherwise armed: the position hold towards a target (LOITER, GUIDED before its first setpoint
  or after a takeoff command, the failsafe hold, RTL), or a descent at ``land_speed_mps`` (LAND,
  RTL's last leg); an armed vehicle on the ground whose target is on the ground idles level;
* disarmed or crashed: motors off.

Failsafe: a vehicle that was following setpoints and receives none for ``setpoint_timeout_s``
holds its position; a new setpoint resumes offboard control; after a further ``land_after_s``
without one it switches to LAND. LAND disarms on touchdown. RTL flies back over the vehicle's
start point at the altitude it had when RTL began, then lands there.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from protocols.mavlink_profile import CopterMode
from sitl.core.dynamics import POSITION, VELOCITY, YAW, Z
from sitl.core.events import ACCEPTED, CommandOutcome, EventKind, FleetEvent, Severity, denied, unsupported
from sitl.core.params import SimParams
from sitl.core.position_hold import PositionHold

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

ARMABLE_MODES = frozenset({CopterMode.GUIDED, CopterMode.LOITER})
MAX_TAKEOFF_ALTITUDE_M = 1000.0
_GUIDED, _LAND, _RTL = int(CopterMode.GUIDED), int(CopterMode.LAND), int(CopterMode.RTL)


class Autopilot:
    """Flags, targets and setpoints of N vehicles, and the logic between them.

    The autopilot reads the fleet's ``state`` (12, N) and ``on_ground`` (N,) arrays, which the
    fleet updates in place, and never writes them.

    Attributes:
        armed, crashed, following, failsafe, takeoff_active, rtl_descending: (N,) flags.
        mode: (N,) ArduPilot Copter mode numbers.
        last_setpoint_us: (N,) simulated time of each vehicle's last attitude setpoint, −1 if none.
        setpoint_euler_rad: (3, N) last commanded attitude (paper frame).
        setpoint_thrust_n: (N,) last commanded collective thrust.
        target_enu_m: (3, N) position-hold target; target_yaw_rad (N,) its heading.
        home_xy_m: (2, N) where RTL returns to (the start points).
    """

    def __init__(
        self, params: SimParams, state: FloatArray, on_ground: BoolArray, home_xy_m: FloatArray
    ) -> None:
        """Start every vehicle disarmed in LOITER, holding where it is."""
        count = state.shape[1]
        self._state = state
        self._on_ground = on_ground
        self.home_xy_m = np.array(home_xy_m, dtype=float)
        self.armed = np.zeros(count, dtype=bool)
        self.crashed = np.zeros(count, dtype=bool)
        self.following = np.zeros(count, dtype=bool)
        self.failsafe = np.zeros(count, dtype=bool)
        self.takeoff_active = np.zeros(count, dtype=bool)
        self.rtl_descending = np.zeros(count, dtype=bool)
        self.mode = np.full(count, int(CopterMode.LOITER), dtype=np.int64)
        self.failsafe_since_us = np.zeros(count, dtype=np.int64)
        self.last_setpoint_us = np.full(count, -1, dtype=np.int64)
        self.setpoint_euler_rad = np.zeros((3, count))
        self.setpoint_euler_rad[2] = state[YAW]
        self.setpoint_thrust_n = np.zeros(count)
        self.target_enu_m = np.array(state[POSITION])
        self.target_yaw_rad = np.array(state[YAW])
        self._hold_euler = np.zeros((3, count))
        self._hold_thrust = np.zeros(count)
        self._holding = np.zeros(count, dtype=bool)
        self._any_holding = False
        self._hold_integral = np.zeros((3, count))  # the hold's velocity-loop integral (m/s²)
        self._hold_t_us = 0  # when the hold was last updated
        self.set_params(params)

    def set_params(self, params: SimParams) -> None:
        """Adopt new parameters (after a PARAM_SET); flags and targets are kept."""
        self.params = params
        self._hold = PositionHold(params.autopilot, params.vehicle)
        vehicle = params.vehicle
        self._weight_n = vehicle.mass_kg * vehicle.gravity_mps2
        self._timeout_us = round(params.failsafe.setpoint_timeout_s * 1e6)
        self._land_after_us = round(params.failsafe.land_after_s * 1e6)
        self._tick_us = round(1e6 / params.autopilot.outer_rate_hz)
        self._changed()

    def _changed(self) -> None:
        """Flags or targets changed outside the outer loop: run it at the next physics step."""
        self._next_tick_us = -1

    # ----- commands -------------------------------------------------------------------------

    def _hold_here(self, i: int) -> None:
        self.target_enu_m[:, i] = self._state[POSITION, i]
        self.target_yaw_rad[i] = self._state[YAW, i]
        self._changed()

    def arm(self, i: int) -> CommandOutcome:
        """Arm vehicle ``i`` (it then holds or idles where it is)."""
        if self.crashed[i]:
            return denied("crashed: the vehicle cannot be armed again")
        if self.armed[i]:
            return ACCEPTED
        if self.mode[i] not in ARMABLE_MODES:
            return denied(f"cannot arm in {CopterMode(self.mode[i]).name}; switch to GUIDED or LOITER")
        self.armed[i] = True
        self.following[i] = self.failsafe[i] = self.takeoff_active[i] = False
        self._hold_here(i)
        return ACCEPTED

    def disarm(self, i: int, force: bool = False) -> CommandOutcome:
        """Disarm vehicle ``i``; refused in flight unless ``force`` (the vehicle then falls)."""
        if not self.armed[i]:
            return ACCEPTED
        if not self._on_ground[i] and not force:
            return denied("in flight: land first, or force the disarm")
        self._disarm(i)
        self._changed()
        return ACCEPTED

    def _disarm(self, i: int) -> None:
        self.armed[i] = False
        self.following[i] = self.failsafe[i] = self.takeoff_active[i] = False

    def set_mode(self, i: int, mode: int) -> tuple[CommandOutcome, bool]:
        """Switch vehicle ``i`` to ``mode`` (a Copter custom mode number).

        Returns:
            The outcome and whether the mode actually changed.
        """
        try:
            new_mode = CopterMode(mode)
        except ValueError:
            names = ", ".join(m.name for m in CopterMode)
            return unsupported(f"mode {mode} is not supported; use one of {names}"), False
        if self.crashed[i]:
            return denied("crashed: no mode change"), False
        if self.mode[i] == new_mode:
            return ACCEPTED, False
        self.mode[i] = int(new_mode)
        self.following[i] = self.failsafe[i] = self.takeoff_active[i] = False
        self._hold_here(i)
        self.rtl_descending[i] = new_mode is CopterMode.RTL and bool(self._on_ground[i])
        if new_mode is CopterMode.RTL:
            self.target_enu_m[:2, i] = self.home_xy_m[:, i]
        return ACCEPTED, True

    def takeoff(self, i: int, altitude_m: float) -> CommandOutcome:
        """Climb to ``altitude_m`` metres above the ground and hold (GUIDED, armed, on the ground)."""
        if not (math.isfinite(altitude_m) and 0.0 < altitude_m <= MAX_TAKEOFF_ALTITUDE_M):
            return denied(f"takeoff altitude must be in (0, {MAX_TAKEOFF_ALTITUDE_M:g}] m, got {altitude_m}")
        if self.crashed[i]:
            return denied("crashed")
        if self.mode[i] != CopterMode.GUIDED:
            return denied("takeoff needs GUIDED mode")
        if not self.armed[i]:
            return denied("takeoff needs the vehicle armed")
        if not self._on_ground[i]:
            return denied("already flying")
        self._hold_here(i)
        self.target_enu_m[2, i] = altitude_m
        self.takeoff_active[i] = True
        self.following[i] = self.failsafe[i] = False
        self.last_setpoint_us[i] = -1
        return ACCEPTED

    def set_attitude_target(
        self, i: int, t_us: int, euler_rad: tuple[float, float, float] | None, thrust_n: float | None
    ) -> CommandOutcome:
        """Store an attitude (paper frame, rad) and/or thrust (N) setpoint; ``None`` keeps the old.

        Values are checked by the fleet; this records them and restarts the failsafe timer.
        """
        if self.crashed[i]:
            return denied("crashed")
        if self.last_setpoint_us[i] < 0 and not self.following[i]:
            # The first setpoint: fields it leaves out start from a level hover.
            self.setpoint_euler_rad[:, i] = (0.0, 0.0, self._state[YAW, i])
            self.setpoint_thrust_n[i] = self._weight_n
        if euler_rad is not None:
            self.setpoint_euler_rad[:, i] = euler_rad
        if thrust_n is not None:
            self.setpoint_thrust_n[i] = thrust_n
        self.last_setpoint_us[i] = t_us
        self._changed()
        return ACCEPTED

    def mark_crashed(self, i: int) -> None:
        """Crash vehicle ``i``: motors off for good."""
        self.crashed[i] = True
        self._disarm(i)
        self._changed()

    # ----- per step -------------------------------------------------------------------------

    def offboard_active(self) -> BoolArray:
        """(N,) armed, GUIDED, following setpoints and not in failsafe: what lockstep waits for."""
        return self.armed & (self.mode == _GUIDED) & self.following

    def landing(self) -> BoolArray:
        """(N,) armed and descending to land (LAND, or RTL over home)."""
        mode = self.mode
        return self.armed & ((mode == _LAND) | ((mode == _RTL) & self.rtl_descending))

    def steps_until_tick(self, t_us: int, step_us: int) -> int:
        """Physics steps from ``t_us`` (just updated) before the outer loop must run again, >= 1.

        Until then :meth:`update` returns the same setpoints, so they may be integrated together.
        """
        return max(1, -(-(self._next_tick_us - t_us) // step_us))

    def update(self, t_us: int, events: list[FleetEvent]) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Advance the state machine to ``t_us`` and return this step's setpoints (read only).

        Returns:
            ``(euler_d_rad (3, N), thrust_n (N,), motors_on (N,))``.
        """
        if t_us >= self._next_tick_us:
            if self._all_following(t_us):  # the mode logic would change nothing; nobody holds
                self._holding[:] = False
                self._any_holding = False
                self._next_tick_us = self._first_tick_with_a_stale_setpoint(t_us)
            else:
                self._transitions(t_us, events)
                holding = self.armed & ~self.offboard_active()
                self._hold_integral[:, holding & ~self._holding] = 0.0  # a hold begins from nothing
                self._holding = holding
                self._any_holding = np.count_nonzero(self._holding) > 0
                if self._any_holding:
                    self._update_hold(t_us)
                self._next_tick_us = t_us + self._tick_us
        if not self._any_holding:
            return self.setpoint_euler_rad, self.setpoint_thrust_n, self.armed
        euler_d = np.where(self._holding, self._hold_euler, self.setpoint_euler_rad)
        thrust = np.where(self._holding, self._hold_thrust, self.setpoint_thrust_n)
        return euler_d, thrust, self.armed

    def _all_following(self, t_us: int) -> bool:
        """True when every vehicle is in offboard flight: armed in GUIDED, following setpoints that
        are still fresh at ``t_us``, no failsafe or takeoff pending.

        Then :meth:`_transitions` has nothing to do (nothing starts, nothing is lost, no failsafe
        timer runs, no vehicle outside GUIDED lands, no takeoff completes) and nobody holds: the
        tick of a swarm in lockstep flight costs these few array operations instead of the
        state machine's.
        """
        following = self.following
        if (
            np.count_nonzero(following) != following.size
            or np.count_nonzero(self.failsafe)
            or np.count_nonzero(self.takeoff_active)
        ):
            return False
        last = self.last_setpoint_us
        flying = (t_us - last <= self._timeout_us) & (last >= 0) & self.armed & (self.mode == _GUIDED)
        return np.count_nonzero(flying) == flying.size

    def _first_tick_with_a_stale_setpoint(self, t_us: int) -> int:
        """The first tick after ``t_us`` (on its ``outer_rate_hz`` grid) at which a setpoint is stale.

        Called when every vehicle is in offboard flight (:meth:`_all_following`). Until a setpoint
        goes stale the ticks in between would change nothing: only a command (which makes the next
        step tick, :meth:`_changed`) or a stale setpoint starts a transition, and nobody holds. A
        setpoint received at ``last`` is stale from ``last + timeout + 1`` µs on (``fresh`` is
        ``t − last <= timeout``).
        """
        stale_at_us = int(self.last_setpoint_us.min()) + self._timeout_us + 1
        ticks = max(1, -(-(stale_at_us - t_us) // self._tick_us))
        return t_us + ticks * self._tick_us

    def _update_hold(self, t_us: int) -> None:
        """Recompute the position hold's setpoints for every vehicle (used where holding).

        The velocity loop's integral grows only for holding vehicles off the ground; on the ground
        (idling, or before a take-off has lifted it) it is cleared, so ground contact never winds it up.
        """
        state = self._state
        autopilot = self.params.autopilot
        landing = self.landing()
        dt_s = min(max(t_us - self._hold_t_us, 0), self._tick_us) * 1e-6
        self._hold_t_us = t_us
        demand = self._hold.velocity_demand(state[POSITION], self.target_enu_m)
        demand[2] = np.where(landing, -autopilot.land_speed_mps, demand[2])
        self._hold_integral[:, self._on_ground] = 0.0
        hold_euler, hold_thrust, self._hold_integral = self._hold.setpoint(
            state[VELOCITY],
            demand,
            self.target_yaw_rad,
            integral_mps2=self._hold_integral,
            integrate=self._holding & ~self._on_ground,
            dt_s=dt_s,
        )
        idle = self._on_ground & ((self.target_enu_m[2] <= autopilot.takeoff_reached_m) | landing)
        hold_euler[:2, idle] = 0.0
        hold_thrust[idle] = autopilot.idle_thrust_fraction * self._weight_n
        self._hold_euler, self._hold_thrust = hold_euler, hold_thrust

    def _transitions(self, t_us: int, events: list[FleetEvent]) -> None:
        """The mode logic of one step; the common all-offboard case costs a few array operations.

        Flags are tested with ``np.count_nonzero``, a third of ``ndarray.any``'s cost on the small
        arrays of a swarm (this runs at every outer-loop tick).
        """
        fresh = (t_us - self.last_setpoint_us <= self._timeout_us) & (self.last_setpoint_us >= 0)
        guided = self.mode == _GUIDED
        start = self.armed & guided & fresh & ~self.following
        if np.count_nonzero(start):
            self.following |= start
            self.failsafe &= ~start
            self.takeoff_active &= ~start
        lost = self.following & ~fresh
        if np.count_nonzero(lost):
            for i in np.flatnonzero(lost):
                self.following[i] = False
                self.failsafe[i] = True
                self.failsafe_since_us[i] = t_us
                self._hold_here(int(i))
                events.append(
                    _event(i, EventKind.FAILSAFE, Severity.WARNING, "Failsafe: setpoints lost, holding", t_us)
                )
        if np.count_nonzero(self.failsafe):
            for i in np.flatnonzero(self.failsafe & (t_us - self.failsafe_since_us >= self._land_after_us)):
                self.set_mode(int(i), CopterMode.LAND)
                events.append(
                    _event(i, EventKind.FAILSAFE, Severity.CRITICAL, "Failsafe: no setpoints, landing", t_us)
                )
                events.append(_event(i, EventKind.MODE, Severity.INFO, "Mode LAND", t_us))
        if np.count_nonzero(self.armed & ~guided):
            self._landing_transitions(t_us, events)
        if np.count_nonzero(self.takeoff_active):
            reached = self.takeoff_active & (
                np.abs(self._state[Z] - self.target_enu_m[2]) <= self.params.autopilot.takeoff_reached_m
            )
            for i in np.flatnonzero(reached):
                self.takeoff_active[i] = False
                events.append(_event(i, EventKind.TAKEOFF_DONE, Severity.INFO, "Takeoff complete", t_us))

    def _landing_transitions(self, t_us: int, events: list[FleetEvent]) -> None:
        rtl = self.armed & (self.mode == _RTL) & ~self.rtl_descending
        if np.count_nonzero(rtl):
            offset = self._state[POSITION][:2] - self.home_xy_m
            arrived = rtl & (np.hypot(offset[0], offset[1]) <= self.params.autopilot.rtl_arrive_m)
            self.rtl_descending |= arrived
        for i in np.flatnonzero(self.landing() & self._on_ground):
            self._disarm(int(i))
            events.append(_event(i, EventKind.LANDED, Severity.INFO, "Landed", t_us))
            events.append(_event(i, EventKind.DISARMED, Severity.INFO, "Disarmed", t_us))


def _event(i: np.integer | int, kind: EventKind, severity: Severity, text: str, t_us: int) -> FleetEvent:
    return FleetEvent(int(i), kind, severity, text, t_us)
