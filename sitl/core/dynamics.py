"""Rigid-body quadrotor dynamics (paper Eq. 11–12 as corrected in DESIGN.md), RK4, ground contact.

State layout, component-major for N vehicles: ``state`` is (12, N), rows in the paper's order
``[φ, φ̇, θ, θ̇, ψ, ψ̇, x, ẋ, y, ẏ, z, ż]``: ENU world, FLU body, Z-Y-X Euler angles in rad and
their rates in rad/s, positions in m and velocities in m/s. Keeping components in rows makes
every term of the model one numpy operation over all vehicles, so an RK4 step costs a few dozen
array operations whatever N is.

Rotor speeds are held constant over a physics step (the mixer updates them between steps), so
the collective thrust u1, the torques u2..u4 and the gyroscopic speed Ω are computed once per
step into :class:`StepInputs`, not four times inside RK4. The air-relative drag uses the wind at
the start of the step for the same reason.

Added to the paper's model (DESIGN.md): linear drag ``−c (v − w)`` per axis against the
air-relative velocity, and a ground plane at z = 0 (:func:`ground_contact`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sitl.core.params import VehicleParams

FloatArray = NDArray[np.float64]

STATE_SIZE = 12
ROLL, ROLL_RATE, PITCH, PITCH_RATE, YAW, YAW_RATE, X, VX, Y, VY, Z, VZ = range(STATE_SIZE)
ANGLES = slice(0, 6, 2)  # φ, θ, ψ
ANGLE_RATES = slice(1, 6, 2)  # φ̇, θ̇, ψ̇
POSITION = slice(6, 12, 2)  # x, y, z
VELOCITY = slice(7, 12, 2)  # ẋ, ẏ, ż
_GROUND_RESET = np.array([ROLL, ROLL_RATE, PITCH, PITCH_RATE, YAW_RATE, VX, VY, VZ])


# Row gathers that turn the model into a few whole-array operations (see derivative()).
_COUPLING_LEFT = np.array([PITCH_RATE, ROLL_RATE, ROLL_RATE])  # θ̇, φ̇, φ̇
_COUPLING_RIGHT = np.array([YAW_RATE, YAW_RATE, PITCH_RATE])  # ψ̇, ψ̇, θ̇
# The trig table rows: 0-2 sin φ, θ, ψ; 3-5 cos φ, θ, ψ; 6 one; 7 −sin φ; 8 zero. Then
# [Ux, Uy, Uz] = P[0:3] + P[3:6] with P = T[F1] T[F2] T[F3] (Eq. 11's thrust direction):
# Ux = cφ sθ cψ + sφ sψ, Uy = cφ sθ sψ − sφ cψ, Uz = cφ cθ.
_TRIG_ROWS = 9
_F1 = np.array([3, 3, 3, 0, 7, 8])
_F2 = np.array([1, 1, 4, 2, 5, 8])
_F3 = np.array([5, 2, 6, 6, 6, 8])


@dataclass(frozen=True)
class ModelConstants:
    """The coefficients of Eq. 11–12 derived from :class:`VehicleParams`.

    Attributes:
        a: (3, 1) inertia coupling (a1, a3, a5) = ((Jy − Jz)/Jx, (Jz − Jx)/Jy, (Jx − Jy)/Jz).
        gyro: (3, 1) gyroscopic gains (a2, a4, 0) = (Jr/Jx, −Jr/Jy, 0), 1/s per rad/s of Ω.
        b: (3, 1) torque gains (b1, b2, b3) = (l/Jx, l/Jy, 1/Jz).
        mix: (4, 4) Eq. 12, ``[u1, u2, u3, u4] = mix @ ω²`` (u1..u3 in N, u4 in N·m).
        input_matrix: (4, 4) ``diag(1/m, b1, b2, b3) @ mix``: ω² to [u1/m, b1 u2, b2 u3, b3 u4].
        gyro_signs: (4,) Ω = gyro_signs @ ω = ω1 − ω2 + ω3 − ω4.
        drag_per_mass: (3, 1) linear drag over mass, 1/s.
        mass_kg: m.
        gravity_mps2: g.
    """

    a: FloatArray
    gyro: FloatArray
    b: FloatArray
    mix: FloatArray
    input_matrix: FloatArray
    gyro_signs: FloatArray
    drag_per_mass: FloatArray
    mass_kg: float
    gravity_mps2: float

    @classmethod
    def from_params(cls, vehicle: VehicleParams) -> ModelConstants:
        """Derive the coefficients of the model from the vehicle's parameters."""
        jx, jy, jz = vehicle.jx_kg_m2, vehicle.jy_kg_m2, vehicle.jz_kg_m2
        kt, kd = vehicle.k_thrust, vehicle.k_drag
        mix = np.array(
            [
                [kt, kt, kt, kt],
                [kt, -kt, -kt, kt],
                [kt, kt, -kt, -kt],
                [-kd, kd, -kd, kd],
            ]
        )
        b = np.array([[vehicle.arm_m / jx], [vehicle.arm_m / jy], [1.0 / jz]])
        return cls(
            a=np.array([[(jy - jz) / jx], [(jz - jx) / jy], [(jx - jy) / jz]]),
            gyro=np.array([[vehicle.jr_kg_m2 / jx], [-vehicle.jr_kg_m2 / jy], [0.0]]),
            b=b,
            mix=mix,
            input_matrix=np.vstack([[1.0 / vehicle.mass_kg], b]) * mix,
            gyro_signs=np.array([1.0, -1.0, 1.0, -1.0]),
            drag_per_mass=np.asarray(vehicle.drag_n_per_mps, dtype=float)[:, None] / vehicle.mass_kg,
            mass_kg=vehicle.mass_kg,
            gravity_mps2=vehicle.gravity_mps2,
        )


@dataclass(frozen=True)
class StepInputs:
    """What stays constant over one physics step, for N vehicles.

    Attributes:
        thrust_per_mass: (N,) u1/m, m/s².
        torque_acc: (3, N) b ⊙ [u2, u3, u4], rad/s².
        gyro_omega: (3, N) [a2 Ω, a4 Ω, 0], 1/s.
        acc_const: (3, N) the acceleration that does not depend on the state: drag of the wind
            (c/m) w minus gravity on z, m/s².
    """

    thrust_per_mass: FloatArray
    torque_acc: FloatArray
    gyro_omega: FloatArray
    acc_const: FloatArray


class Workspace:
    """Scratch arrays for :func:`derivative` and :func:`coupling_acceleration` for N vehicles.

    Only a speed device: passing one avoids allocating the temporaries at every call.
    """

    def __init__(self, count: int) -> None:
        """Allocate for ``count`` vehicles."""
        self.left = np.empty((3, count))
        self.right = np.empty((3, count))
        self.trig = np.empty((_TRIG_ROWS, count))
        self.trig[6] = 1.0
        self.trig[8] = 0.0
        self.f1 = np.empty((6, count))
        self.f2 = np.empty((6, count))
        self.drag = np.empty((3, count))


def rotor_forces(rotor_speed_rad_s: FloatArray, constants: ModelConstants) -> FloatArray:
    """Eq. 12: ``[u1, u2, u3, u4]`` (4, N) from rotor speeds (4, N) in rad/s."""
    return constants.mix @ np.square(rotor_speed_rad_s)


def coupling_acceleration(
    state: FloatArray,
    gyro_omega: FloatArray,
    constants: ModelConstants,
    out: FloatArray | None = None,
    work: Workspace | None = None,
) -> FloatArray:
    """The angular accelerations that are not torque inputs: inertia coupling and gyroscopic terms.

    ``[a1 θ̇ψ̇ + a2 θ̇Ω, a3 φ̇ψ̇ + a4 φ̇Ω, a5 φ̇θ̇]`` (3, N) in rad/s², shared by the model and by
    the backstepping controller, which cancels exactly these terms (Eq. 23). Computed as
    ``[θ̇, φ̇, φ̇] ⊙ (a ⊙ [ψ̇, ψ̇, θ̇] + [a2 Ω, a4 Ω, 0])``.

    Args:
        state: (12, N) state (only the rates are read).
        gyro_omega: (3, N) the products [a2 Ω, a4 Ω, 0] (see :class:`StepInputs`), 1/s.
        constants: model coefficients.
        out: optional (3, N) result buffer.
        work: optional scratch buffers.
    """
    work = Workspace(state.shape[1]) if work is None else work
    result = np.empty((3, state.shape[1])) if out is None else out
    state.take(_COUPLING_LEFT, axis=0, out=work.left)
    state.take(_COUPLING_RIGHT, axis=0, out=work.right)
    work.right *= constants.a
    work.right += gyro_omega
    return np.multiply(work.left, work.right, out=result)


def wind_acceleration(wind_enu_mps: FloatArray, constants: ModelConstants) -> FloatArray:
    """The state-independent acceleration (…, 3, N): drag of the wind (c/m) w, minus g on z, m/s².

    ``wind_enu_mps`` is (3, N), or (S, 3, N) for the winds of S successive physics steps.
    """
    acc = constants.drag_per_mass * wind_enu_mps
    acc[..., 2, :] -= constants.gravity_mps2
    return acc


def step_inputs(
    rotor_speed_rad_s: FloatArray,
    wind_enu_mps: FloatArray,
    constants: ModelConstants,
    acc_const: FloatArray | None = None,
) -> StepInputs:
    """Form the per-step constants from rotor speeds (4, N) in rad/s and the wind (3, N) in m/s.

    ``acc_const`` may pass :func:`wind_acceleration` of an unchanged wind to save recomputing it.
    """
    scaled = constants.input_matrix @ np.square(rotor_speed_rad_s)
    return StepInputs(
        thrust_per_mass=scaled[0],
        torque_acc=scaled[1:],
        gyro_omega=constants.gyro * (constants.gyro_signs @ rotor_speed_rad_s),
        acc_const=wind_acceleration(wind_enu_mps, constants) if acc_const is None else acc_const,
    )


class _Views:
    """Row views of one (state, derivative, workspace) triple, made once and reused.

    Slicing costs about as much as a small array operation; the integrator calls the model with
    the same few buffers every step, so it keeps their views instead of re-slicing each time.
    """

    __slots__ = (
        "acc_out",
        "angles",
        "angular_out",
        "cos",
        "even_out",
        "f1_head",
        "f1_tail",
        "neg_sin_roll",
        "odd",
        "out",
        "sin",
        "sin_roll",
        "state",
        "velocity",
        "work",
    )

    def __init__(self, state: FloatArray, out: FloatArray, work: Workspace) -> None:
        self.state, self.out, self.work = state, out, work
        self.odd, self.angles, self.velocity = state[1::2], state[ANGLES], state[VELOCITY]
        self.even_out, self.angular_out, self.acc_out = out[0::2], out[ANGLE_RATES], out[VELOCITY]
        trig = work.trig
        self.sin, self.cos, self.sin_roll, self.neg_sin_roll = trig[0:3], trig[3:6], trig[0], trig[7]
        self.f1_head, self.f1_tail = work.f1[0:3], work.f1[3:6]


def _evaluate(v: _Views, inputs: StepInputs, constants: ModelConstants) -> FloatArray:
    work = v.work
    np.copyto(v.even_out, v.odd)
    angular = v.angular_out
    coupling_acceleration(v.state, inputs.gyro_omega, constants, out=angular, work=work)
    angular += inputs.torque_acc
    trig = work.trig
    np.sin(v.angles, out=v.sin)
    np.cos(v.angles, out=v.cos)
    np.negative(v.sin_roll, out=v.neg_sin_roll)
    f1, f2 = work.f1, work.f2
    trig.take(_F1, axis=0, out=f1)
    trig.take(_F2, axis=0, out=f2)
    f1 *= f2
    trig.take(_F3, axis=0, out=f2)
    f1 *= f2
    acc = v.acc_out
    np.add(v.f1_head, v.f1_tail, out=acc)
    acc *= inputs.thrust_per_mass
    np.multiply(constants.drag_per_mass, v.velocity, out=work.drag)
    acc -= work.drag
    acc += inputs.acc_const
    return v.out


def derivative(
    state: FloatArray,
    inputs: StepInputs,
    constants: ModelConstants,
    out: FloatArray | None = None,
    work: Workspace | None = None,
) -> FloatArray:
    """The model's right-hand side ``ẋ = f(x, u)`` (Eq. 11 corrected) for a (12, N) state.

    Pure: the result depends only on the arguments (``out`` and ``work`` are only where it is
    written and where temporaries live). About twenty whole-array operations, whatever N is:
    ``ṗ = v``; the angular accelerations are :func:`coupling_acceleration` plus the torque
    inputs; ``v̇ = (u1/m) [Ux, Uy, Uz] − (c/m) v + (c/m) w − g e_z`` with the thrust direction
    ``[Ux, Uy, Uz]`` formed from a table of sines and cosines by row gathers.
    """
    d = np.empty_like(state) if out is None else out
    return _evaluate(_Views(state, d, Workspace(state.shape[1]) if work is None else work), inputs, constants)


def model_derivative(
    state: FloatArray, rotor_speed_rad_s: FloatArray, wind_enu_mps: FloatArray, vehicle: VehicleParams
) -> FloatArray:
    """``f(state, rotor speeds, wind, params) -> dstate``: the model as one pure function.

    Args:
        state: (12, N) state in the paper's order.
        rotor_speed_rad_s: (4, N) rotor speeds ω1..ω4, rad/s.
        wind_enu_mps: (3, N) air velocity, m/s.
        vehicle: the airframe parameters.
    """
    constants = ModelConstants.from_params(vehicle)
    return derivative(state, step_inputs(rotor_speed_rad_s, wind_enu_mps, constants), constants)


class Rk4Integrator:
    """Classic fourth-order Runge–Kutta at a fixed step, in place, with preallocated buffers."""

    def __init__(self, count: int, constants: ModelConstants) -> None:
        """Prepare buffers for ``count`` vehicles."""
        self.constants = constants
        self._k = np.empty((4, STATE_SIZE, count))
        self._stage = np.empty((STATE_SIZE, count))
        self._work = Workspace(count)
        self._stage_views = [_Views(self._stage, k, self._work) for k in self._k[1:]]
        self._state_views: _Views | None = None

    def step(self, state: FloatArray, inputs: StepInputs, dt_s: float) -> None:
        """Advance ``state`` (12, N) by ``dt_s`` seconds in place, inputs held constant."""
        k1, k2, k3, k4 = self._k
        stage, constants = self._stage, self.constants
        views = self._state_views
        if views is None or views.state is not state:
            views = self._state_views = _Views(state, k1, self._work)
        v2, v3, v4 = self._stage_views
        _evaluate(views, inputs, constants)
        np.multiply(k1, 0.5 * dt_s, out=stage)
        stage += state
        _evaluate(v2, inputs, constants)
        np.multiply(k2, 0.5 * dt_s, out=stage)
        stage += state
        _evaluate(v3, inputs, constants)
        np.multiply(k3, dt_s, out=stage)
        stage += state
        _evaluate(v4, inputs, constants)
        k2 += k3
        k2 *= 2.0
        k2 += k1
        k2 += k4
        k2 *= dt_s / 6.0
        state += k2


def rk4_step(
    state: FloatArray,
    rotor_speed_rad_s: FloatArray,
    wind_enu_mps: FloatArray,
    vehicle: VehicleParams,
    dt_s: float,
) -> FloatArray:
    """One RK4 step of the bare model (no ground, no autopilot), returning a new (12, N) state."""
    constants = ModelConstants.from_params(vehicle)
    new_state = np.array(state, dtype=float)
    Rk4Integrator(new_state.shape[1], constants).step(
        new_state, step_inputs(rotor_speed_rad_s, wind_enu_mps, constants), dt_s
    )
    return new_state


def bare_physics_steps(
    state: FloatArray,
    rotor_speed_rad_s: FloatArray,
    wind_enu_mps: FloatArray,
    vehicle: VehicleParams,
    *,
    dt_s: float,
    steps: int,
) -> FloatArray:
    """``steps`` RK4 steps of the bare model with constant inputs: the benchmark's baseline.

    What a plain vectorised numpy simulator does per step (form the inputs, one RK4 step) with no
    autopilot, wind model, ground, collisions or bookkeeping, so that ``benchmarks/`` can print
    ``Fleet.step`` beside it and the ratio is our overhead. Returns the final state (a copy).
    """
    constants = ModelConstants.from_params(vehicle)
    result = np.array(state, dtype=float)
    integrator = Rk4Integrator(result.shape[1], constants)
    for _ in range(steps):
        integrator.step(result, step_inputs(rotor_speed_rad_s, wind_enu_mps, constants), dt_s)
    return result


def ground_contact(state: FloatArray) -> tuple[NDArray[np.bool_], FloatArray]:
    """Enforce the ground plane z >= 0 in place; report who touches it and how fast.

    A vehicle at or below the ground and not rising rests on its legs: it is put on z = 0, level
    (φ = θ = 0, heading kept), with zero velocity and rates. Lifting off needs thrust above the
    weight, which the next step's integration provides.

    Returns:
        ``(on_ground, impact_speed_mps)``: (N,) contact flags, and the downward speed each vehicle
        hit the ground with this step (0 where not in contact), m/s.
    """
    on_ground = (state[Z] <= 0.0) & (state[VZ] <= 0.0)
    impact = np.where(on_ground, -state[VZ], 0.0)
    if on_ground.any():
        columns = np.flatnonzero(on_ground)
        state[Z, columns] = 0.0
        state[np.ix_(_GROUND_RESET, columns)] = 0.0
    return on_ground, impact
