"""The compiled physics step: attitude loop, mixer, RK4 and ground contact, several steps per call.

The numpy version of one physics step (:mod:`sitl.core.attitude_control`, :mod:`sitl.core.mixer`,
:mod:`sitl.core.dynamics`) is a few dozen whole-array operations, each costing about a microsecond
of numpy call overhead however small N is: about 100 µs per 2 ms step at N = 4. This module runs
the same arithmetic, in the same order (so results agree to rounding; no fastmath), as one numba
function over plain loops, and runs as many physics steps per call as the caller allows.

Between two ticks of the autopilot's outer loop the setpoints and the motor flags do not change,
so the fleet calls :func:`advance` once per tick interval, with the wind of each of those steps
when it changes (known ahead unless it depends on where the vehicles fly). What may happen in
between is the crash checks' business (:mod:`sitl.core.world`), which run in Python on the state
after the call. So that skipping them for the steps inside a call changes nothing, the kernel
stops after the first step at which any of those checks could find something or would refresh
its caches (see :class:`~sitl.core.world.CrashGuard`); the fleet then runs them exactly as after
every step, and skips them when nothing is due after the last step.

Arrays are component-major as in :mod:`sitl.core.dynamics`: state (12, N), rotor speeds (4, N).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from sitl.core.dynamics import ModelConstants
from sitl.core.params import AutopilotParams, VehicleParams
from sitl.core.world import CrashGuard

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# Layout of the coefficient vector (one array argument instead of a dozen scalars).
_ANGLE_GAIN, _RATE_GAIN, _INV_B, _COUPLING, _GYRO, _DRAG = 0, 3, 6, 9, 12, 15
_MAX_SQ, _LAG, _DT, _CRASH_SPEED, _COEFFS = 18, 19, 20, 21, 22


def kernel_coefficients(
    gains: AutopilotParams, vehicle: VehicleParams, constants: ModelConstants, lag: float, dt_s: float
) -> FloatArray:
    """Pack the per-airframe numbers the kernel reads into one vector.

    Args:
        gains: backstepping gains k1..k6, 1/s.
        vehicle: rotor speed limit and crash speed.
        constants: the model's coefficients.
        lag: the mixer's rotor lag factor per physics step (1 without lag).
        dt_s: physics step, s.
    """
    k_odd = np.array([gains.k1, gains.k3, gains.k5])
    k_even = np.array([gains.k2, gains.k4, gains.k6])
    b = constants.b[:, 0]
    coeffs = np.empty(_COEFFS)
    coeffs[_ANGLE_GAIN : _ANGLE_GAIN + 3] = (1.0 + k_odd * k_even) / b
    coeffs[_RATE_GAIN : _RATE_GAIN + 3] = (k_odd + k_even) / b
    coeffs[_INV_B : _INV_B + 3] = 1.0 / b
    coeffs[_COUPLING : _COUPLING + 3] = constants.a[:, 0]
    coeffs[_GYRO : _GYRO + 3] = constants.gyro[:, 0]
    coeffs[_DRAG : _DRAG + 3] = constants.drag_per_mass[:, 0]
    coeffs[_MAX_SQ] = vehicle.omega_max_rad_s**2
    coeffs[_LAG] = lag
    coeffs[_DT] = dt_s
    coeffs[_CRASH_SPEED] = vehicle.crash_speed_mps
    return coeffs


@numba.njit(cache=True)
def _wrap(angle: float) -> float:
    wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
    return wrapped - 2.0 * math.pi if wrapped >= math.pi else wrapped


@numba.njit(cache=True)
def _derivative(  # noqa: PLR0917 (numba: positional arguments)
    s: FloatArray,
    out: FloatArray,
    thrust_pm: float,
    torque: FloatArray,
    gyro: FloatArray,
    acc_const: FloatArray,
    coeffs: FloatArray,
) -> None:
    """Eq. 11 corrected for one vehicle (see :func:`sitl.core.dynamics.derivative`)."""
    for row in range(6):
        out[2 * row] = s[2 * row + 1]
    roll_rate, pitch_rate, yaw_rate = s[1], s[3], s[5]
    out[1] = pitch_rate * (coeffs[_COUPLING] * yaw_rate + gyro[0]) + torque[0]
    out[3] = roll_rate * (coeffs[_COUPLING + 1] * yaw_rate + gyro[1]) + torque[1]
    out[5] = roll_rate * (coeffs[_COUPLING + 2] * pitch_rate + gyro[2]) + torque[2]
    s_roll, s_pitch, s_yaw = math.sin(s[0]), math.sin(s[2]), math.sin(s[4])
    c_roll, c_pitch, c_yaw = math.cos(s[0]), math.cos(s[2]), math.cos(s[4])
    ux = c_roll * s_pitch * c_yaw + s_roll * s_yaw * 1.0
    uy = c_roll * s_pitch * s_yaw + -s_roll * c_yaw * 1.0
    uz = c_roll * c_pitch * 1.0 + 0.0
    out[7] = ux * thrust_pm - coeffs[_DRAG] * s[7] + acc_const[0]
    out[9] = uy * thrust_pm - coeffs[_DRAG + 1] * s[9] + acc_const[1]
    out[11] = uz * thrust_pm - coeffs[_DRAG + 2] * s[11] + acc_const[2]


@numba.njit(cache=True)
def _vehicle_step(  # noqa: PLR0917 (numba: positional arguments)
    state: FloatArray,
    rotor: FloatArray,
    gyro_omega: FloatArray,
    euler_d: FloatArray,
    thrust_n: FloatArray,
    motors_on: BoolArray,
    wind_acc: FloatArray,
    coeffs: FloatArray,
    inverse_mix: FloatArray,
    input_matrix: FloatArray,
    n: int,
    work: FloatArray,
    k: FloatArray,
) -> None:
    """One physics step of vehicle ``n``: backstepping, mixer, inputs, RK4 (ground contact apart).

    ``work`` (44,) and ``k`` (4, 12) are scratch space, allocated once per :func:`_advance` call.
    """
    s, stage, force = work[0:12], work[12:24], work[24:28]
    scaled, torque, gyro, acc_const = work[28:32], work[32:35], work[35:38], work[38:41]
    for row in range(12):
        s[row] = state[row, n]
    for axis in range(3):
        gyro[axis] = gyro_omega[axis, n]
        acc_const[axis] = wind_acc[axis, n]
    # Eq. 23 (sitl.core.attitude_control), zero forces when the motors are off.
    force[0] = thrust_n[n]
    rates = (s[1], s[3], s[5])
    left = (s[3], s[1], s[1])
    right = (s[5], s[5], s[3])
    for axis in range(3):
        error = euler_d[axis, n] - s[2 * axis]
        if axis == 2:
            error = _wrap(error)
        coupling = left[axis] * (coeffs[_COUPLING + axis] * right[axis] + gyro[axis])
        value = coeffs[_ANGLE_GAIN + axis] * error
        value -= coeffs[_RATE_GAIN + axis] * rates[axis]
        value -= coupling * coeffs[_INV_B + axis]
        force[1 + axis] = value
    if not motors_on[n]:
        for row in range(4):
            force[row] = 0.0
    # The mixer (sitl.core.mixer): ω² = M⁻¹ u clipped, then the optional lag.
    lag = coeffs[_LAG]
    for rotor_index in range(4):
        total = 0.0
        for column in range(4):
            total += inverse_mix[rotor_index, column] * force[column]
        command = math.sqrt(min(max(total, 0.0), coeffs[_MAX_SQ]))
        if lag == 1.0:
            rotor[rotor_index, n] = command
        else:
            rotor[rotor_index, n] += (command - rotor[rotor_index, n]) * lag
    # The step's constant inputs (sitl.core.dynamics.step_inputs).
    for row in range(4):
        total = 0.0
        for column in range(4):
            total += input_matrix[row, column] * (rotor[column, n] * rotor[column, n])
        scaled[row] = total
    omega = rotor[0, n] - rotor[1, n] + rotor[2, n] - rotor[3, n]
    for axis in range(3):
        gyro[axis] = coeffs[_GYRO + axis] * omega
        gyro_omega[axis, n] = gyro[axis]
        torque[axis] = scaled[1 + axis]
    # Classic RK4 (sitl.core.dynamics.Rk4Integrator), same operation order.
    dt = coeffs[_DT]
    _derivative(s, k[0], scaled[0], torque, gyro, acc_const, coeffs)
    for row in range(12):
        stage[row] = k[0, row] * (0.5 * dt) + s[row]
    _derivative(stage, k[1], scaled[0], torque, gyro, acc_const, coeffs)
    for row in range(12):
        stage[row] = k[1, row] * (0.5 * dt) + s[row]
    _derivative(stage, k[2], scaled[0], torque, gyro, acc_const, coeffs)
    for row in range(12):
        stage[row] = k[2, row] * dt + s[row]
    _derivative(stage, k[3], scaled[0], torque, gyro, acc_const, coeffs)
    for row in range(12):
        state[row, n] = s[row] + ((k[1, row] + k[2, row]) * 2.0 + k[0, row] + k[3, row]) * (dt / 6.0)


_GROUND_RESET_ROWS = (0, 1, 2, 3, 5, 7, 9, 11)  # dynamics._GROUND_RESET: all but ψ, x, y, z


@numba.njit(cache=True)
def _ground(state: FloatArray, n: int, on_ground: BoolArray, impact: FloatArray) -> None:
    """:func:`sitl.core.dynamics.ground_contact` for vehicle ``n``."""
    touching = state[10, n] <= 0.0 and state[11, n] <= 0.0
    on_ground[n] = touching
    impact[n] = -state[11, n] if touching else 0.0
    if touching:
        state[10, n] = 0.0
        for row in _GROUND_RESET_ROWS:
            state[row, n] = 0.0


@numba.njit(cache=True)
def _checks_due(  # noqa: PLR0917 (numba: positional arguments)
    state: FloatArray,
    on_ground: BoolArray,
    impact: FloatArray,
    coeffs: FloatArray,
    crashed: BoolArray,
    obstacle_at: FloatArray,
    obstacle_free_sq: FloatArray,
    pairs_at: FloatArray,
    half_skin_sq: float,
    candidates: NDArray[np.intp],
    contact_sq: float,
) -> bool:
    """True when a crash check run now could report a crash or refresh a cache (CrashGuard)."""
    count = state.shape[1]
    for n in range(count):
        if on_ground[n] and impact[n] > coeffs[_CRASH_SPEED] and not crashed[n]:
            return True
    if obstacle_free_sq.shape[0] == count:
        for n in range(count):
            moved = 0.0
            for axis in range(3):
                delta = state[6 + 2 * axis, n] - obstacle_at[axis, n]
                moved += delta * delta
            if moved >= obstacle_free_sq[n]:
                return True
    if pairs_at.shape[1] == count:
        for n in range(count):
            moved = 0.0
            for axis in range(3):
                delta = state[6 + 2 * axis, n] - pairs_at[axis, n]
                moved += delta * delta
            if moved > half_skin_sq:
                return True
        for p in range(candidates.shape[0]):
            i, j = candidates[p, 0], candidates[p, 1]
            distance_sq = 0.0
            for axis in range(3):
                delta = state[6 + 2 * axis, i] - state[6 + 2 * axis, j]
                distance_sq += delta * delta
            if distance_sq < contact_sq and not (on_ground[i] and on_ground[j]):
                return True
    return False


@numba.njit(cache=True)
def _advance(  # noqa: PLR0917 (numba: positional arguments)
    state: FloatArray,
    rotor: FloatArray,
    gyro_omega: FloatArray,
    euler_d: FloatArray,
    thrust_n: FloatArray,
    motors_on: BoolArray,
    wind_acc: FloatArray,
    coeffs: FloatArray,
    inverse_mix: FloatArray,
    input_matrix: FloatArray,
    steps: int,
    on_ground: BoolArray,
    impact: FloatArray,
    crashed: BoolArray,
    obstacle_at: FloatArray,
    obstacle_free_sq: FloatArray,
    pairs_at: FloatArray,
    half_skin_sq: float,
    candidates: NDArray[np.intp],
    contact_sq: float,
) -> tuple[int, bool]:
    work = np.empty(44)
    k = np.empty((4, 12))
    count = state.shape[1]
    for step in range(steps):
        wind_step = wind_acc[step if wind_acc.shape[0] > 1 else 0]
        for n in range(count):
            _vehicle_step(
                state,
                rotor,
                gyro_omega,
                euler_d,
                thrust_n,
                motors_on,
                wind_step,
                coeffs,
                inverse_mix,
                input_matrix,
                n,
                work,
                k,
            )
            _ground(state, n, on_ground, impact)
        if _checks_due(
            state,
            on_ground,
            impact,
            coeffs,
            crashed,
            obstacle_at,
            obstacle_free_sq,
            pairs_at,
            half_skin_sq,
            candidates,
            contact_sq,
        ):
            return step + 1, True
    return steps, False


def advance(
    *,
    state: FloatArray,
    rotor_speed_rad_s: FloatArray,
    gyro_omega: FloatArray,
    euler_d_rad: FloatArray,
    thrust_n: FloatArray,
    motors_on: BoolArray,
    wind_acc: FloatArray,
    coefficients: FloatArray,
    inverse_mix: FloatArray,
    input_matrix: FloatArray,
    steps: int,
    on_ground: BoolArray,
    impact_mps: FloatArray,
    guard: CrashGuard,
) -> tuple[int, bool]:
    """Run up to ``steps`` physics steps in place; stop early after one that needs the crash checks.

    Args:
        state: (12, N) state, advanced in place.
        rotor_speed_rad_s: (4, N) rotor speeds, updated in place by the mixer.
        gyro_omega: (3, N) [a2 Ω, a4 Ω, 0] of the previous step's rotor speeds, updated in place.
        euler_d_rad: (3, N) attitude setpoints, paper frame, rad.
        thrust_n: (N,) collective thrust setpoints, N.
        motors_on: (N,) False forces zero thrust and torque.
        wind_acc: (S, 3, N) the state-independent acceleration (wind drag minus g), m/s², of
            each step (S = steps), or one for all (S = 1).
        coefficients: :func:`kernel_coefficients`.
        inverse_mix: (4, 4) M⁻¹ of Eq. 12.
        input_matrix: (4, 4) ``ModelConstants.input_matrix``.
        steps: the most steps to run, >= 1.
        on_ground: (N,) written: ground contact after the last step run.
        impact_mps: (N,) written: the downward speed at contact in that step, m/s.
        guard: when to stop early.

    Returns:
        The number of steps run (1..steps), and whether the crash checks must run now; when
        not, they would find nothing and refresh no cache, so the caller may skip them.
    """
    steps_run, checks_due = _advance(
        state,
        rotor_speed_rad_s,
        gyro_omega,
        euler_d_rad,
        thrust_n,
        motors_on,
        wind_acc,
        coefficients,
        inverse_mix,
        input_matrix,
        steps,
        on_ground,
        impact_mps,
        guard.crashed,
        guard.obstacle_at,
        guard.obstacle_free_sq,
        guard.pairs_at,
        guard.half_skin_sq,
        guard.candidates,
        guard.contact_sq,
    )
    return int(steps_run), bool(checks_due)


def compile_now() -> None:
    """Compile (or load from numba's cache) the kernel now, for a process about to serve vehicles.

    The first :func:`advance` of a process compiles it, about 2 s on a cold cache and 0.15 s from
    the cache in ``__pycache__``; a simulator calls this before it says it is ready, so that no
    simulated step waits for the compiler. Takes the same argument types as the fleet passes.
    """
    empty = np.empty((3, 0))
    advance(
        state=np.zeros((12, 1)),
        rotor_speed_rad_s=np.zeros((4, 1)),
        gyro_omega=np.zeros((3, 1)),
        euler_d_rad=np.zeros((3, 1)),
        thrust_n=np.zeros(1),
        motors_on=np.zeros(1, dtype=bool),
        wind_acc=np.zeros((1, 3, 1)),
        coefficients=np.zeros(_COEFFS),
        inverse_mix=np.eye(4),
        input_matrix=np.eye(4),
        steps=1,
        on_ground=np.zeros(1, dtype=bool),
        impact_mps=np.zeros(1),
        guard=CrashGuard(
            crashed=np.zeros(1, dtype=bool),
            obstacle_at=empty,
            obstacle_free_sq=np.empty(0),
            pairs_at=empty,
            half_skin_sq=0.0,
            candidates=np.empty((0, 2), dtype=np.intp),
            contact_sq=0.0,
        ),
    )
