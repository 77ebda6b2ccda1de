"""``Fleet``: N simulated quadrotors with their onboard autopilots, stepped in simulated time.

The pure core of the SITL (no sockets, no clocks, no global random state). The shell (sitl-io)
turns MAVLink commands into the methods below and :meth:`Fleet.telemetry` into messages; the
control engineer flies GCS control laws against it directly in unit tests.

One physics step (default 2000 µs), in a fixed order, for all vehicles at once:

1. the autopilot's state machine picks each vehicle's attitude and thrust setpoint;
2. the backstepping attitude loop turns setpoints into thrust and torques;
3. the mixer turns those into rotor speeds (clipped, optional lag); crashed or disarmed: 0;
4. the wind at the vehicles; one RK4 step of the rigid-body model;
5. ground contact, then crash checks (hard landing, obstacle, vehicle–vehicle).

Steps 2–5 run compiled (:mod:`sitl.core.kernel`), several physics steps per call between two
ticks of the autopilot's outer loop (the wind of each of those steps sampled ahead, in one call,
unless a shared turbulence field makes it depend on position); the crash checks then run on the
state after the call, and the kernel stops early at any step after which they could find
something. ``numpy_reference=True`` runs the same model one step at a time with the numpy
implementation (:mod:`sitl.core.attitude_control`, :mod:`sitl.core.mixer`,
:mod:`sitl.core.dynamics`) and checks after every step: the tests compare the two.

Indices are 0-based (MAVLink system id − 1). Commands never raise for bad values: they return a
:class:`CommandOutcome` whose reason says why they were refused, and bad values never reach the
state.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from protocols.errors import UserError
from protocols.frames import thrust_newtons, wrap_angle
from protocols.mavlink_profile import CopterMode, system_id_for_index
from protocols.world import World
from sitl.core.attitude_control import BacksteppingAttitude
from sitl.core.autopilot import Autopilot
from sitl.core.dynamics import (
    ANGLE_RATES,
    ANGLES,
    POSITION,
    STATE_SIZE,
    VELOCITY,
    YAW,
    ModelConstants,
    Rk4Integrator,
    ground_contact,
    rotor_forces,
    step_inputs,
    wind_acceleration,
)
from sitl.core.events import CommandOutcome, EventKind, FleetEvent, Severity, denied
from sitl.core.kernel import advance, kernel_coefficients
from sitl.core.mixer import Mixer
from sitl.core.params import SimParams, get_param, param_names, with_param
from sitl.core.telemetry import FleetTelemetry, LandedState, SensorModel
from sitl.core.wind import WindField
from sitl.core.world import CollisionChecker

FloatArray = NDArray[np.float64]

DEFAULT_SPACING_M = 2.0


def default_positions(count: int, spacing_m: float = DEFAULT_SPACING_M) -> FloatArray:
    """Start positions (N, 3) on a square grid ``spacing_m`` apart on the ground, row by row."""
    columns = max(1, math.ceil(math.sqrt(count)))
    index = np.arange(count)
    return np.stack([spacing_m * (index % columns), spacing_m * (index // columns), np.zeros(count)], axis=1)


def _start_poses(
    count: int, world: World, initial_pos_enu_m: ArrayLike | None, initial_yaw_rad: ArrayLike | None
) -> tuple[FloatArray, FloatArray]:
    if initial_pos_enu_m is not None:
        pos, source = np.asarray(initial_pos_enu_m, dtype=float), "initial_pos_enu_m"
    elif world.initial_positions_m is not None:
        pos, source = np.asarray(world.initial_positions_m, dtype=float), "world initial_positions_m"
    else:
        pos, source = default_positions(count), ""
    if pos.shape != (count, 3):
        raise UserError(
            f"{source} has shape {pos.shape}; expected one (x, y, z) for each of {count} vehicles."
        )
    if not np.all(np.isfinite(pos)) or np.any(pos[:, 2] < 0.0):
        raise UserError(f"{source} must be finite with z >= 0 (vehicles start on or above the ground).")
    if initial_yaw_rad is not None:
        yaw, source = np.asarray(initial_yaw_rad, dtype=float), "initial_yaw_rad"
    elif world.initial_yaw_deg is not None:
        yaw, source = np.deg2rad(np.asarray(world.initial_yaw_deg, dtype=float)), "world initial_yaw_deg"
    else:
        yaw = np.zeros(count)
    if yaw.shape != (count,) or not np.all(np.isfinite(yaw)):
        raise UserError(f"{source} must hold one finite heading for each of {count} vehicles.")
    return pos, yaw


def _three_finite_angles(value: ArrayLike) -> tuple[float, float, float] | None:
    """Three finite floats from a (3,) array or sequence, else None (checked with floats: per setpoint)."""
    values = value.tolist() if isinstance(value, np.ndarray) else value
    try:
        roll, pitch, yaw = (float(v) for v in values)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(roll) and math.isfinite(pitch) and math.isfinite(yaw)):
        return None
    return roll, pitch, yaw


class Fleet:
    """N quadrotors, their autopilots and their world, advanced in whole physics steps.

    Not thread-safe: the shell calls it from one thread (commands between steps). Vehicles start
    disarmed in LOITER; one placed above the ground falls unless armed before the first step.

    Attributes:
        count: number of vehicles N.
        time_us: simulated time, µs since start.
        params: the parameters in effect.
        world: the world.
    """

    def __init__(
        self,
        count: int,
        params: SimParams,
        world: World,
        rng: np.random.Generator,
        *,
        initial_pos_enu_m: ArrayLike | None = None,
        initial_yaw_rad: ArrayLike | None = None,
        numpy_reference: bool = False,
    ) -> None:
        """Place the vehicles, disarmed in LOITER, at their start poses.

        Args:
            count: N >= 1.
            params: simulation parameters.
            world: obstacles, wind, start poses (used when the arguments below are ``None``).
            rng: the seed of all randomness; vehicle i's streams depend on it and on i only.
            initial_pos_enu_m: (N, 3) start positions, m; default the world's, else a 2 m grid.
            initial_yaw_rad: (N,) start headings ψ, rad; default the world's, else 0.
            numpy_reference: step with the numpy reference implementation instead of the
                compiled kernel (slower; the same results to rounding).

        Raises:
            UserError: a count below 1 or start poses of the wrong shape or value.
        """
        if count < 1:
            raise UserError(f"the fleet needs at least one vehicle, got count={count}.")
        self.count = count
        self.world = world
        self.time_us = 0
        pos, yaw = _start_poses(count, world, initial_pos_enu_m, initial_yaw_rad)
        self._start_pos = pos.copy()
        self._state = np.zeros((STATE_SIZE, count))
        self._state[POSITION] = pos.T
        self._state[YAW] = yaw
        shared_rng = rng.spawn(1)[0]
        streams = [child.spawn(2) for child in rng.spawn(count)]
        self._wind_field = WindField(world.wind, [s[0] for s in streams], shared_rng)
        self._sensors = SensorModel(params.noise, [s[1] for s in streams])
        self._rotor_speed = np.zeros((4, count))
        self._numpy_reference = numpy_reference
        self._on_ground, self._impact = ground_contact(self._state)
        self._autopilot = Autopilot(params, self._state, self._on_ground, pos[:, :2].T)
        self._wind = self._wind_field.velocity(0, self._state[POSITION])
        self._apply_params(params)

    def _apply_params(self, params: SimParams) -> None:
        self.params = params
        self._constants = ModelConstants.from_params(params.vehicle)
        self._dt_s = params.physics_step_us * 1e-6
        self._max_thrust_n = params.vehicle.max_thrust_n
        self._integrator = Rk4Integrator(self.count, self._constants)
        self._mixer = Mixer(params.vehicle, self._constants, self._dt_s)
        self._attitude = BacksteppingAttitude(params.autopilot, self._constants, self.count)
        self._collisions = CollisionChecker(self.world, params.vehicle.radius_m)
        self._sensors.set_noise(params.noise)
        self._autopilot.set_params(params)
        self._gyro = np.zeros((3, self.count))  # [a2 Ω, a4 Ω, 0] of the last step's rotor speeds
        self._wind_acc = wind_acceleration(self._wind, self._constants)
        self._coefficients = kernel_coefficients(
            params.autopilot, params.vehicle, self._constants, self._mixer.lag, self._dt_s
        )

    # ----- time -----------------------------------------------------------------------------

    def step(self, duration_us: int) -> list[FleetEvent]:
        """Advance ``duration_us`` µs (a whole number of physics steps, >= 0).

        Returns:
            The events of the interval, in time order.

        Raises:
            ValueError: ``duration_us`` is negative or not a multiple of the physics step.
        """
        step_us = self.params.physics_step_us
        if duration_us < 0 or duration_us % step_us:
            raise ValueError(f"duration {duration_us} us is not a whole number of {step_us} us physics steps")
        events: list[FleetEvent] = []
        remaining = duration_us // step_us
        while remaining > 0:
            remaining -= self._advance(remaining, events)
        return events

    def _advance(self, max_steps: int, events: list[FleetEvent]) -> int:
        """Run 1..``max_steps`` physics steps with this step's setpoints; returns how many ran."""
        state = self._state
        t_us = self.time_us
        step_us = self.params.physics_step_us
        euler_d, thrust_n, motors_on = self._autopilot.update(t_us, events)
        steps = 1
        if not self._numpy_reference:
            steps = min(max_steps, self._autopilot.steps_until_tick(t_us, step_us))
        wind_acc = self._wind_acc[None]  # (1, 3, N): the same for every step
        winds = None
        if not self._wind_field.is_constant:
            if self._wind_field.depends_on_position:
                steps = 1  # the wind of a later step depends on where this one ends
            winds = self._wind_field.velocities(t_us + step_us * np.arange(steps), state[POSITION])
            self._wind = winds[0]
            wind_acc = wind_acceleration(winds, self._constants)
            self._wind_acc = wind_acc[0]
        checks_due = True
        if self._numpy_reference:
            self._numpy_step(euler_d, thrust_n, motors_on)
        else:
            steps, checks_due = advance(
                state=state,
                rotor_speed_rad_s=self._rotor_speed,
                gyro_omega=self._gyro,
                euler_d_rad=np.ascontiguousarray(euler_d),
                thrust_n=np.ascontiguousarray(thrust_n),
                motors_on=motors_on,
                wind_acc=wind_acc,
                coefficients=self._coefficients,
                inverse_mix=self._mixer.inverse,
                input_matrix=self._constants.input_matrix,
                steps=steps,
                on_ground=self._on_ground,
                impact_mps=self._impact,
                guard=self._collisions.guard(state[POSITION], self._autopilot.crashed),
            )
        if winds is not None:  # the wind of the last step run, as the reference would hold it
            self._wind, self._wind_acc = winds[steps - 1], wind_acc[steps - 1]
        self.time_us = t_us + steps * step_us
        if checks_due:
            self._check_crashes(self._on_ground, self._impact, events)
        return steps

    def _numpy_step(self, euler_d: FloatArray, thrust_n: FloatArray, motors_on: NDArray[np.bool_]) -> None:
        """One physics step with the numpy reference implementation (see the module docstring)."""
        state = self._state
        forces = self._attitude.forces(state, euler_d, thrust_n, self._gyro)
        if not motors_on.all():
            forces[:, ~motors_on] = 0.0
        self._mixer.update(self._rotor_speed, forces)
        inputs = step_inputs(self._rotor_speed, self._wind, self._constants, self._wind_acc)
        self._gyro = inputs.gyro_omega
        self._integrator.step(state, inputs, self._dt_s)
        on_ground, impact = ground_contact(state)
        self._on_ground[...] = on_ground
        self._impact[...] = impact

    def _check_crashes(
        self, on_ground: NDArray[np.bool_], impact_mps: FloatArray, events: list[FleetEvent]
    ) -> None:
        crashed = self._autopilot.crashed
        t_us = self.time_us
        if np.count_nonzero(on_ground):
            for i in np.flatnonzero((impact_mps > self.params.vehicle.crash_speed_mps) & ~crashed):
                self._crash(int(i), f"Crash: hit the ground at {impact_mps[i]:.1f} m/s", events, t_us)
        pos = self._state[POSITION]
        if self._collisions.has_obstacles:
            for i in np.flatnonzero(self._collisions.obstacle_contacts(pos) & ~crashed):
                self._crash(int(i), "Crash: hit an obstacle", events, t_us)
        for i, j in self._collisions.vehicle_contacts(pos, ~on_ground):
            for me, other in ((int(i), int(j)), (int(j), int(i))):
                if not crashed[me]:
                    self._crash(
                        me, f"Crash: collided with vehicle {system_id_for_index(other)}", events, t_us
                    )

    def _crash(self, i: int, text: str, events: list[FleetEvent], t_us: int) -> None:
        self._autopilot.mark_crashed(i)
        self._rotor_speed[:, i] = 0.0
        events.append(FleetEvent(i, EventKind.CRASH, Severity.CRITICAL, text, t_us))

    # ----- commands -------------------------------------------------------------------------

    def _check_index(self, i: int) -> CommandOutcome | None:
        if not 0 <= i < self.count:
            return denied(f"no vehicle with index {i} (the fleet has {self.count})")
        return None

    def arm(self, i: int) -> CommandOutcome:
        """Arm vehicle ``i`` (refused when crashed or in LAND/RTL)."""
        return self._check_index(i) or self._autopilot.arm(i)

    def disarm(self, i: int, force: bool = False) -> CommandOutcome:
        """Disarm vehicle ``i``; refused in flight unless ``force`` (then it falls)."""
        return self._check_index(i) or self._autopilot.disarm(i, force)

    def set_mode(self, i: int, mode: CopterMode | int) -> CommandOutcome:
        """Switch vehicle ``i`` to a Copter mode (GUIDED, LOITER, RTL, LAND); others UNSUPPORTED."""
        refused = self._check_index(i)
        if refused:
            return refused
        outcome, _ = self._autopilot.set_mode(i, int(mode))
        return outcome

    def takeoff(self, i: int, altitude_m: float) -> CommandOutcome:
        """Climb to ``altitude_m`` m and hold (vehicle armed, in GUIDED, on the ground)."""
        return self._check_index(i) or self._autopilot.takeoff(i, float(altitude_m))

    def land(self, i: int) -> CommandOutcome:
        """Land where it is (switches to LAND; disarms on touchdown)."""
        return self.set_mode(i, CopterMode.LAND)

    def set_attitude_target(
        self, i: int, euler_rad: ArrayLike | None, thrust_normalised: float | None
    ) -> CommandOutcome:
        """Set the attitude setpoint (paper frame [φ, θ, ψ], rad) and/or normalised thrust (0..1).

        ``None`` leaves that field as it was (MAVLink type_mask). Restarts the failsafe timer.
        Refused, without touching the state: NaN or infinite values, |φ| > π, |θ| > π/2, thrust
        outside [0, 1], or a crashed vehicle.
        """
        refused = self._check_index(i)
        if refused:
            return refused
        euler = None
        if euler_rad is not None:
            euler = _three_finite_angles(euler_rad)
            if euler is None:
                return denied("attitude setpoint must be three finite angles")
            if abs(euler[0]) > math.pi or abs(euler[1]) > math.pi / 2.0:
                return denied("attitude setpoint out of range (|roll| <= pi, |pitch| <= pi/2)")
        thrust_n = None
        if thrust_normalised is not None:
            value = float(thrust_normalised)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                return denied(f"thrust must be in [0, 1], got {thrust_normalised}")
            thrust_n = float(thrust_newtons(value, self._max_thrust_n))
        return self._autopilot.set_attitude_target(i, self.time_us, euler, thrust_n)

    # ----- parameters -----------------------------------------------------------------------

    def param_names(self) -> list[str]:
        """Every parameter name (PARAM_VALUE index order)."""
        return param_names()

    def get_param(self, name: str) -> float:
        """A parameter's value (raises :class:`ParamError` for unknown names)."""
        return get_param(self.params, name)

    def set_param(self, name: str, value: float) -> float:
        """Set a parameter for every vehicle and return the value now in effect.

        Raises:
            ParamError: unknown or read-only name, or a value the model refuses; nothing changes.
        """
        self._apply_params(with_param(self.params, name, float(value)))
        return self.get_param(name)

    # ----- observation ----------------------------------------------------------------------

    @property
    def start_pos_enu_m(self) -> FloatArray:
        """(N, 3) start positions, ENU metres: each vehicle's home (HOME_POSITION, RTL's target)."""
        return self._start_pos.copy()

    def offboard_active(self) -> NDArray[np.bool_]:
        """(N,) armed, in GUIDED and following setpoints now (what lockstep waits for).

        Cheaper than :meth:`telemetry`, for the shell to recheck after a command.
        """
        return self._autopilot.offboard_active()

    def true_state(self) -> FloatArray:
        """A copy of the exact (12, N) state in the paper's order (for tests; no noise)."""
        return self._state.copy()

    def telemetry(self) -> FleetTelemetry:
        """What every vehicle reports now (sensor noise applied where configured, angles wrapped)."""
        state = self._state
        autopilot = self._autopilot
        pos, vel, euler, rates = self._sensors.measure(
            state[POSITION].T, state[VELOCITY].T, state[ANGLES].T, state[ANGLE_RATES].T
        )
        euler = wrap_angle(euler)  # the state's ψ keeps counting turns; report it in [−π, π)
        landed = np.full(self.count, int(LandedState.IN_AIR), dtype=np.int64)
        landed[autopilot.landing()] = LandedState.LANDING
        landed[autopilot.takeoff_active] = LandedState.TAKEOFF
        landed[self._on_ground] = LandedState.ON_GROUND
        return FleetTelemetry(
            t_us=self.time_us,
            pos_enu_m=pos,
            vel_enu_mps=vel,
            euler_rad=euler,
            euler_rates_rad_s=rates,
            thrust_n=rotor_forces(self._rotor_speed, self._constants)[0],
            rotor_speed_rad_s=self._rotor_speed.T.copy(),
            armed=autopilot.armed.copy(),
            mode=autopilot.mode.copy(),
            landed_state=landed,
            crashed=autopilot.crashed.copy(),
            offboard_active=autopilot.offboard_active(),
            last_setpoint_t_us=autopilot.last_setpoint_us.copy(),
            wind_enu_mps=self._wind.T.copy(),
        )
