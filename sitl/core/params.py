"""Every number of the simulated quadrotor, its onboard autopilot and failsafes, in one model.

The models are frozen pydantic v2 (unknown fields rejected, no NaN) with SI units and radians
inside; a few autopilot limits read better in degrees and say so in their name. The MAVLink
parameter table at the bottom gives each field an upper-case name of at most 16 characters, so a
GCS (or MAVProxy) can read and set them over the parameter protocol; a set that would make the
model invalid is refused with the reason.

Every field has a physical range (on the field: a 20 g to 20 kg airframe, inertias of 1e-5 to
1 kg·m², a thrust-to-weight ratio of 1.2 to 10, gains up to 100/s, no gain so fast that the
physics step cannot follow it), so that no accepted value can make the simulation diverge:
``VEH_MASS_KG = 1e-5`` was accepted (a thrust-to-weight ratio of 30,000) and the vehicles flew
off until their telemetry no longer fitted its fields and the simulator exited.

Defaults: the paper's Table I (Choutri et al. 2019) for the rigid body. The paper gives no rotor
inertia or rotor speed limit; we take Jr = 6e-5 kg·m² (a 5-inch propeller and bell) and
ω_max = 44 rad/s, which with Table I's kT = 0.001 N/(rad/s)² gives a maximum collective thrust
of 4·kT·ω_max² = 7.74 N, a thrust-to-weight ratio of 3.04, and a hover speed of 25.3 rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from protocols.frames import normalised_thrust
from protocols.mavlink_profile import PARAM_HOVER_THRUST, PARAM_MASS_KG, PARAM_MAX_THRUST_N

Vec3 = tuple[float, float, float]

MAX_THRUST_TO_WEIGHT = 10.0
"""The largest ratio of maximum thrust to weight (racing quadrotors reach 8)."""
MAX_INERTIA_RATIO = 100.0
"""The largest ratio between two moments of inertia (a flat quadrotor's is about 2)."""
MAX_DRAG_N_PER_MPS = 10.0
"""The largest linear drag coefficient, N per m/s."""
MAX_GAIN_STEP = 0.5
"""The largest product of an attitude gain (1/s) and the physics step (s) the loop follows."""


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class VehicleParams(_Frozen):
    """The rigid body, rotors and airframe (paper Eq. 11–12, Table I).

    Attributes:
        mass_kg: m, kg.
        jx_kg_m2, jy_kg_m2, jz_kg_m2: body moments of inertia, kg·m².
        jr_kg_m2: rotor moment of inertia (gyroscopic term Ω), kg·m².
        arm_m: l, distance from the centre to a rotor, m.
        k_thrust: kT, thrust per rotor speed squared, N/(rad/s)².
        k_drag: kD, reaction torque per rotor speed squared, N·m/(rad/s)².
        omega_max_rad_s: the highest rotor speed, rad/s (the mixer clips ω² to [0, ω_max²]).
        drag_n_per_mps: linear drag coefficient per ENU axis, N per m/s of air-relative velocity
            (how wind acts on the vehicle).
        motor_tau_s: first-order rotor-speed lag time constant, s; 0 is instantaneous.
        radius_m: the vehicle's collision radius, m.
        crash_speed_mps: touching the ground faster than this (downwards) is a crash, m/s.
        gravity_mps2: g, m/s².
    """

    mass_kg: float = Field(default=0.26, ge=0.02, le=20.0)
    jx_kg_m2: float = Field(default=0.00065, ge=1e-5, le=1.0)
    jy_kg_m2: float = Field(default=0.00065, ge=1e-5, le=1.0)
    jz_kg_m2: float = Field(default=0.0014, ge=1e-5, le=1.0)
    jr_kg_m2: float = Field(default=6e-5, ge=0.0, le=1e-2)
    arm_m: float = Field(default=0.125, ge=0.02, le=2.0)
    k_thrust: float = Field(default=0.001, ge=1e-7, le=1.0)
    k_drag: float = Field(default=0.00002, ge=1e-9, le=0.1)
    omega_max_rad_s: float = Field(default=44.0, ge=1.0, le=10_000.0)
    drag_n_per_mps: Vec3 = (0.1, 0.1, 0.1)
    motor_tau_s: float = Field(default=0.0, ge=0.0, le=1.0)
    radius_m: float = Field(default=0.2, ge=0.02, le=5.0)
    crash_speed_mps: float = Field(default=3.0, gt=0.0, le=50.0)
    gravity_mps2: float = Field(default=9.81, ge=1.0, le=30.0)

    @model_validator(mode="after")
    def _can_fly(self) -> VehicleParams:
        if not all(0.0 <= drag <= MAX_DRAG_N_PER_MPS for drag in self.drag_n_per_mps):
            raise ValueError(f"drag_n_per_mps must be within 0..{MAX_DRAG_N_PER_MPS} on every axis")
        ratio = self.max_thrust_n / (self.mass_kg * self.gravity_mps2)
        if ratio <= 1.2:
            raise ValueError(
                f"the vehicle cannot fly: maximum thrust {self.max_thrust_n:.3g} N is only {ratio:.2f} "
                "times its weight (need > 1.2); raise omega_max_rad_s or k_thrust, or lower mass_kg"
            )
        if ratio > MAX_THRUST_TO_WEIGHT:
            raise ValueError(
                f"maximum thrust {self.max_thrust_n:.3g} N is {ratio:.3g} times the weight (at most "
                f"{MAX_THRUST_TO_WEIGHT:g}): no multirotor is that light for its motors"
            )
        inertias = (self.jx_kg_m2, self.jy_kg_m2, self.jz_kg_m2)
        if max(inertias) > MAX_INERTIA_RATIO * min(inertias):
            raise ValueError(f"the moments of inertia differ by more than {MAX_INERTIA_RATIO:g} times")
        return self

    @property
    def max_thrust_n(self) -> float:
        """Collective thrust with every rotor at ω_max, N (read-only, derived)."""
        return 4.0 * self.k_thrust * self.omega_max_rad_s**2

    @property
    def hover_thrust_normalised(self) -> float:
        """The normalised collective thrust that carries the weight, m·g / max thrust (derived).

        The same 0..1 scale as SET_ATTITUDE_TARGET's thrust (``protocols.frames`` maps both), so
        a GCS can start its thrust from ArduPilot's ``MOT_THST_HOVER``.
        """
        return float(normalised_thrust(self.mass_kg * self.gravity_mps2, self.max_thrust_n))

    @property
    def hover_omega_rad_s(self) -> float:
        """Rotor speed at which the four rotors carry the weight, rad/s."""
        return math.sqrt(self.mass_kg * self.gravity_mps2 / (4.0 * self.k_thrust))


class AutopilotParams(_Frozen):
    """The onboard autopilot: attitude backstepping gains, position hold, takeoff, landing.

    The attitude loop is the paper's backstepping (Eq. 14–23); per axis the error dynamics are
    ``ë + (k_odd + k_even) ė + (k_odd k_even + 1) e = 0``, so equal gains k give a damping ratio
    k/√(k²+1) ≈ 1 and a natural frequency √(k²+1) rad/s.

    Attributes:
        k1, k2: roll backstepping gains (Eq. 23), 1/s.
        k3, k4: pitch gains, 1/s.
        k5, k6: yaw gains, 1/s.
        hold_pos_gain: position-hold speed per metre of error, (m/s)/m.
        hold_vel_gain: position-hold acceleration per m/s of speed error, 1/s.
        max_speed_xy_mps: horizontal speed limit of position hold and RTL, m/s.
        max_climb_mps: climb speed limit (takeoff, RTL), m/s.
        max_descent_mps: descent speed limit in position hold, m/s.
        land_speed_mps: descent speed in LAND, m/s.
        max_tilt_deg: tilt limit of position hold, degrees.
        idle_thrust_fraction: thrust of an armed vehicle idling on the ground, fraction of weight.
        takeoff_reached_m: takeoff is complete within this distance of the target altitude, m.
        rtl_arrive_m: RTL starts descending within this horizontal distance of home, m.
        outer_rate_hz: rate of the autopilot's outer loop, Hz: the mode logic (failsafe timers,
            touchdown, takeoff and RTL progress) and the position hold's attitude and thrust
            setpoint. A command is acted on at the next physics step whatever the rate; the
            attitude loop runs every physics step. Real autopilots run position control at
            50–400 Hz; the hold's own bandwidth is about 1 rad/s.
    """

    k1: float = Field(default=15.0, gt=0.0, le=100.0)
    k2: float = Field(default=15.0, gt=0.0, le=100.0)
    k3: float = Field(default=15.0, gt=0.0, le=100.0)
    k4: float = Field(default=15.0, gt=0.0, le=100.0)
    k5: float = Field(default=8.0, gt=0.0, le=100.0)
    k6: float = Field(default=8.0, gt=0.0, le=100.0)
    hold_pos_gain: float = Field(default=1.2, gt=0.0, le=20.0)
    hold_vel_gain: float = Field(default=3.0, gt=0.0, le=20.0)
    max_speed_xy_mps: float = Field(default=3.0, gt=0.0, le=30.0)
    max_climb_mps: float = Field(default=1.5, gt=0.0, le=20.0)
    max_descent_mps: float = Field(default=1.0, gt=0.0, le=20.0)
    land_speed_mps: float = Field(default=0.5, gt=0.0, le=10.0)
    max_tilt_deg: float = Field(default=30.0, gt=0.0, lt=80.0)
    idle_thrust_fraction: float = Field(default=0.1, ge=0.0, lt=1.0)
    takeoff_reached_m: float = Field(default=0.2, gt=0.0, le=10.0)
    rtl_arrive_m: float = Field(default=0.5, gt=0.0, le=100.0)
    outer_rate_hz: float = Field(default=100.0, ge=1.0, le=1000.0)


class FailsafeParams(_Frozen):
    """What a vehicle does when its offboard setpoints stop.

    Attributes:
        setpoint_timeout_s: after this long without SET_ATTITUDE_TARGET an offboard vehicle
            holds position, s.
        land_after_s: after holding this much longer it switches to LAND, s.
    """

    setpoint_timeout_s: float = Field(default=0.5, ge=0.01, le=60.0)
    land_after_s: float = Field(default=5.0, ge=0.0, le=3600.0)


class SensorNoise(_Frozen):
    """Standard deviations of the white noise added to telemetry (0 = exact).

    Attributes:
        pos_m: position noise per ENU axis, m.
        vel_mps: velocity noise per ENU axis, m/s.
        euler_rad: attitude noise per Euler angle, rad.
        rate_rad_s: Euler-rate noise, rad/s.
    """

    pos_m: float = Field(default=0.0, ge=0.0, le=10.0)
    vel_mps: float = Field(default=0.0, ge=0.0, le=10.0)
    euler_rad: float = Field(default=0.0, ge=0.0, le=1.0)
    rate_rad_s: float = Field(default=0.0, ge=0.0, le=10.0)

    @property
    def enabled(self) -> bool:
        """True when any noise is configured."""
        return max(self.pos_m, self.vel_mps, self.euler_rad, self.rate_rad_s) > 0.0


class SimParams(_Frozen):
    """Everything the SITL core needs besides the world.

    Attributes:
        physics_step_us: fixed RK4 step, µs (default 2000).
        vehicle: the airframe.
        autopilot: the onboard controllers.
        failsafe: setpoint-loss behaviour.
        noise: sensor noise.
    """

    physics_step_us: int = Field(default=2000, gt=0, le=100_000)
    vehicle: VehicleParams = Field(default_factory=VehicleParams)
    autopilot: AutopilotParams = Field(default_factory=AutopilotParams)
    failsafe: FailsafeParams = Field(default_factory=FailsafeParams)
    noise: SensorNoise = Field(default_factory=SensorNoise)

    @model_validator(mode="after")
    def _step_follows_the_gains(self) -> SimParams:
        gains = self.autopilot
        fastest = max(gains.k1, gains.k2, gains.k3, gains.k4, gains.k5, gains.k6)
        if fastest * self.physics_step_us * 1e-6 > MAX_GAIN_STEP:
            raise ValueError(
                f"an attitude gain of {fastest:g}/s is too fast for a {self.physics_step_us} us physics "
                f"step (gain x step must be at most {MAX_GAIN_STEP:g})"
            )
        return self


@dataclass(frozen=True)
class ParamSpec:
    """Where a MAVLink parameter lives in :class:`SimParams`.

    Attributes:
        section: the SimParams field holding the sub-model (``vehicle``, ``autopilot`` ...), or
            ``""`` for a top-level field.
        field: the field (or derived property) name.
        index: the component for tuple fields, else ``None``.
        read_only: derived or fixed at start-up; sets are refused.
    """

    section: str
    field: str
    index: int | None = None
    read_only: bool = False


PARAM_TABLE: dict[str, ParamSpec] = {
    PARAM_MASS_KG: ParamSpec("vehicle", "mass_kg"),
    PARAM_MAX_THRUST_N: ParamSpec("vehicle", "max_thrust_n", read_only=True),
    "VEH_JX": ParamSpec("vehicle", "jx_kg_m2"),
    "VEH_JY": ParamSpec("vehicle", "jy_kg_m2"),
    "VEH_JZ": ParamSpec("vehicle", "jz_kg_m2"),
    "VEH_JR": ParamSpec("vehicle", "jr_kg_m2"),
    "VEH_ARM_M": ParamSpec("vehicle", "arm_m"),
    "VEH_KT": ParamSpec("vehicle", "k_thrust"),
    "VEH_KD": ParamSpec("vehicle", "k_drag"),
    "VEH_OMEGA_MAX": ParamSpec("vehicle", "omega_max_rad_s"),
    "VEH_DRAG_X": ParamSpec("vehicle", "drag_n_per_mps", 0),
    "VEH_DRAG_Y": ParamSpec("vehicle", "drag_n_per_mps", 1),
    "VEH_DRAG_Z": ParamSpec("vehicle", "drag_n_per_mps", 2),
    "VEH_MOT_TAU_S": ParamSpec("vehicle", "motor_tau_s"),
    "VEH_RADIUS_M": ParamSpec("vehicle", "radius_m"),
    "VEH_CRASH_MPS": ParamSpec("vehicle", "crash_speed_mps"),
    "VEH_GRAVITY": ParamSpec("vehicle", "gravity_mps2"),
    "ATT_K1": ParamSpec("autopilot", "k1"),
    "ATT_K2": ParamSpec("autopilot", "k2"),
    "ATT_K3": ParamSpec("autopilot", "k3"),
    "ATT_K4": ParamSpec("autopilot", "k4"),
    "ATT_K5": ParamSpec("autopilot", "k5"),
    "ATT_K6": ParamSpec("autopilot", "k6"),
    "ATT_TILT_MAX_DEG": ParamSpec("autopilot", "max_tilt_deg"),
    "POS_P": ParamSpec("autopilot", "hold_pos_gain"),
    "POS_VEL_P": ParamSpec("autopilot", "hold_vel_gain"),
    "POS_SPEED_XY": ParamSpec("autopilot", "max_speed_xy_mps"),
    "POS_SPEED_UP": ParamSpec("autopilot", "max_climb_mps"),
    "POS_SPEED_DN": ParamSpec("autopilot", "max_descent_mps"),
    "LAND_SPEED": ParamSpec("autopilot", "land_speed_mps"),
    "IDLE_THR_FRAC": ParamSpec("autopilot", "idle_thrust_fraction"),
    "TKOFF_REACHED_M": ParamSpec("autopilot", "takeoff_reached_m"),
    "RTL_ARRIVE_M": ParamSpec("autopilot", "rtl_arrive_m"),
    "AP_OUTER_HZ": ParamSpec("autopilot", "outer_rate_hz"),
    "FS_SP_TIMEOUT": ParamSpec("failsafe", "setpoint_timeout_s"),
    "FS_LAND_AFTER": ParamSpec("failsafe", "land_after_s"),
    "NOISE_POS_M": ParamSpec("noise", "pos_m"),
    "NOISE_VEL_MPS": ParamSpec("noise", "vel_mps"),
    "NOISE_EULER_RAD": ParamSpec("noise", "euler_rad"),
    "NOISE_RATE_RAD": ParamSpec("noise", "rate_rad_s"),
    "SIM_STEP_US": ParamSpec("", "physics_step_us", read_only=True),
    # ArduPilot's name, so that tools which read it from ArduCopter read it here too. Last, so the
    # indices of the parameters before it stay as they were.
    PARAM_HOVER_THRUST: ParamSpec("vehicle", "hover_thrust_normalised", read_only=True),
}


class ParamError(ValueError):
    """A parameter name is unknown, read-only, or its value would make the model invalid."""


def param_names() -> list[str]:
    """All parameter names, in table order (the PARAM_VALUE index order)."""
    return list(PARAM_TABLE)


def _spec(name: str) -> ParamSpec:
    try:
        return PARAM_TABLE[name]
    except KeyError:
        raise ParamError(f"unknown parameter {name!r}") from None


def get_param(params: SimParams, name: str) -> float:
    """The value of parameter ``name`` as a float (units as in the field's docstring)."""
    spec = _spec(name)
    holder = getattr(params, spec.section) if spec.section else params
    value = getattr(holder, spec.field)
    return float(value if spec.index is None else value[spec.index])


def with_param(params: SimParams, name: str, value: float) -> SimParams:
    """A copy of ``params`` with parameter ``name`` set to ``value``, fully re-validated.

    Raises:
        ParamError: unknown or read-only name, non-finite value, or a value that the model refuses
            (the message says why).
    """
    spec = _spec(name)
    if spec.read_only:
        raise ParamError(f"parameter {name} is read-only")
    if not math.isfinite(value):
        raise ParamError(f"parameter {name} must be a finite number, got {value}")
    data = params.model_dump()
    holder = data[spec.section] if spec.section else data
    if spec.index is None:
        holder[spec.field] = value
    else:
        components = list(holder[spec.field])
        components[spec.index] = value
        holder[spec.field] = tuple(components)
    try:
        return SimParams.model_validate(data)
    except ValidationError as error:
        reasons = "; ".join(item["msg"] for item in error.errors())
        raise ParamError(f"parameter {name} = {value} refused: {reasons}") from None
