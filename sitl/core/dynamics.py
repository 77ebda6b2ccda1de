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


@dataclass(frozen=True)
class ModelConstants:
    """The coefficients of Eq. 11–12 derived from :class:`VehicleParams`.

    Attributes:
        a: (a1, a3, a5): inertia coupling, a1 = (Jy − Jz)/Jx, a3 = (Jz − Jx)/Jy, a5 = (Jx − Jy)/Jz.
        gyro: (a2, a4) = (Jr/Jx, −Jr/Jy), rad/s² per (rad/s)².
        b: (3, 1) torque gains (b1, b2, b3) = (l/Jx, l/Jy, 1/Jz).
        mix: (4, 4) Eq. 12, ``[u1, u2, u3, u4] = mix @ ω²`` (u1..u3 in N, u4 in N·m).
        drag_per_mass: (3, 1) linear drag over mass, 1/s.
        mass_kg: m.
        gravity_mps2: g.
    """

    a: tuple[float, float, float]
    gyro: tuple[float, float]
    b: FloatArray
    mix: FloatArray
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
        return cls(
            a=((jy - jz) / jx, (jz - jx) / jy, (jx - jy) / jz),
            gyro=(vehicle.jr_kg_m2 / jx, -vehicle.jr_kg_m2 / jy),
            b=np.array([[vehicle.arm_m / jx], [vehicle.arm_m / jy], [1.0 / jz]]),
            mix=mix,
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
        gyro_omega: (2, N) [a2 Ω, a4 Ω], 1/s.
        acc_const: (3, N) the acceleration that does not depend on the state: drag of the wind
            (c/m) w minus gravity on z, m/s².
    """

    thrust_per_mass: FloatArray
    torque_acc: FloatArray
    gyro_omega: FloatArray
    acc_const: FloatArray


def rotor_forces(rotor_speed_rad_s: FloatArray, constants: ModelConstants) -> FloatArray:
    """Eq. 12: ``[u1, u2, u3, u4]`` (4, N) from rotor speeds (4, N) in rad/s."""
    return constants.mix @ np.square(rotor_speed_rad_s)


def gyro_speed(rotor_speed_rad_s: FloatArray) -> FloatArray:
    """The gyroscopic rotor speed Ω = ω1 − ω2 + ω3 − ω4 (N,), rad/s."""
    w = rotor_speed_rad_s
    return w[0] - w[1] + w[2] - w[3]


def coupling_acceleration(
    rates: FloatArray, gyro_omega: FloatArray, constants: ModelConstants, out: FloatArray | None = None
) -> FloatArray:
    """The angular accelerations that are not torque inputs: inertia coupling and gyroscopic terms.

    ``[a1 θ̇ψ̇ + a2 θ̇Ω, a3 φ̇ψ̇ + a4 φ̇Ω, a5 φ̇θ̇]`` (3, N) in rad/s², shared by the model and by
    the backstepping controller, which cancels exactly these terms (Eq. 23).

    Args:
        rates: (3, N) Euler rates [φ̇, θ̇, ψ̇], rad/s.
        gyro_omega: (2, N) the products [a2 Ω, a4 Ω] (see :class:`StepInputs`), 1/s.
        constants: model coefficients.
        out: optional (3, N) buffer.
    """
    a1, a3, a5 = constants.a
    result = np.empty_like(rates) if out is None else out
    roll_rate, pitch_rate, yaw_rate = rates
    np.multiply(a1, yaw_rate, out=result[0])
    result[0] += gyro_omega[0]
    result[0] *= pitch_rate
    np.multiply(a3, yaw_rate, out=result[1])
    result[1] += gyro_omega[1]
    result[1] *= roll_rate
    np.multiply(roll_rate, pitch_rate, out=result[2])
    result[2] *= a5
    return result


def step_inputs(
    rotor_speed_rad_s: FloatArray, wind_enu_mps: FloatArray, constants: ModelConstants
) -> StepInputs:
    """Form the per-step constants from rotor speeds (4, N) in rad/s and the wind (3, N) in m/s."""
    forces = rotor_forces(rotor_speed_rad_s, constants)
    acc_const = constants.drag_per_mass * wind_enu_mps
    acc_const[2] -= constants.gravity_mps2
    return StepInputs(
        thrust_per_mass=forces[0] / constants.mass_kg,
        torque_acc=constants.b * forces[1:],
        gyro_omega=np.array(constants.gyro)[:, None] * gyro_speed(rotor_speed_rad_s),
        acc_const=acc_const,
    )


def derivative(
    state: FloatArray, inputs: StepInputs, constants: ModelConstants, out: FloatArray | None = None
) -> FloatArray:
    """The model's right-hand side ``ẋ = f(x, u)`` (Eq. 11 corrected) for a (12, N) state.

    Pure: the result depends only on the arguments (``out`` is just where it is written).
    """
    d = np.empty_like(state) if out is None else out
    d[0::2] = state[1::2]
    coupling_acceleration(state[ANGLE_RATES], inputs.gyro_omega, constants, out=d[ANGLE_RATES])
    d[ANGLE_RATES] += inputs.torque_acc
    sin = np.sin(state[ANGLES])
    cos = np.cos(state[ANGLES])
    (s_roll, s_pitch, s_yaw), (c_roll, c_pitch, c_yaw) = sin, cos
    acc = d[VELOCITY]
    cr_sp = c_roll * s_pitch
    np.multiply(cr_sp, c_yaw, out=acc[0])
    acc[0] += s_roll * s_yaw
    np.multiply(cr_sp, s_yaw, out=acc[1])
    acc[1] -= s_roll * c_yaw
    np.multiply(c_roll, c_pitch, out=acc[2])
    acc *= inputs.thrust_per_mass
    acc -= constants.drag_per_mass * state[VELOCITY]
    acc += inputs.acc_const
    return d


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

    def step(self, state: FloatArray, inputs: StepInputs, dt_s: float) -> None:
        """Advance ``state`` (12, N) by ``dt_s`` seconds in place, inputs held constant."""
        k1, k2, k3, k4 = self._k
        stage = self._stage
        constants = self.constants
        derivative(state, inputs, constants, out=k1)
        np.multiply(k1, 0.5 * dt_s, out=stage)
        stage += state
        derivative(stage, inputs, constants, out=k2)
        np.multiply(k2, 0.5 * dt_s, out=stage)
        stage += state
        derivative(stage, inputs, constants, out=k3)
        np.multiply(k3, dt_s, out=stage)
        stage += state
        derivative(stage, inputs, constants, out=k4)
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
