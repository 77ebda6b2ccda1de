"""A disturbance observer: the acceleration the air (wind, drag) adds to what a vehicle commands.

Neither control law has integral action: in a steady crosswind the leader's backstepping settles
where its position error pays for the wind's drag, ``(1 + k_p k_v) e = d`` (3 m/s of wind on the
SITL's airframe, ``d = (c/m) w = 1.15 m/s²``: 0.20–0.26 m downwind all flight), and a follower's
sliding mode where ``λ (k + η/Φ) e = d``. Rather than integrating each law's tracking error, the
vehicle estimates ``d`` itself, per ENU axis, from what it measures and what it commanded:

    â_k   = (v_k − v_{k−1}) / T                       measured acceleration over the last period
    m_k   = m_{k−1} + α (u_{k−2} − m_{k−1})          the attitude loop's lag on the command u
    r_k   = â_k − ½ (m_{k−1} + m_k) + c v̄_k           what the command and the drag do not explain
    d̂_k   = d̂_{k−1} + β (r_k − d̂_{k−1})               low-pass, time constant ``tau_s``

(``α = 1 − e^{−T/τ_a}``, ``β = 1 − e^{−T/τ}``, ``v̄_k = ½ (v_{k−1} + v_k)``, ``c`` the nominal
linear drag per unit mass) and the command becomes ``u = a_law − d̂``. The drag the vehicle's own
motion makes, ``−c v``, is in the model, so ``d̂`` is the air's share alone, ``c w`` in a steady
wind ``w``, constant while the vehicle manoeuvres: left to the estimate, the drag of every
acceleration reads as a disturbance that the estimate follows τ late, and S1's steady formation
RMS rose from 0.0057 to 0.0064–0.0067 m (in process, ``tests/unit/gcs/swarm_harness.py``). Why an
observer and not an integrator on the error:

* it is a property of the vehicle in the air, not of a reference: a formation switch, a hold, a
  change of role (leader ↔ follower), a step of the slots or the convergence from scattered
  starts put large errors into both laws without changing ``d̂``, so none of them winds it up;
* one mechanism serves both laws and every topology, and the laws' Lyapunov arguments are kept:
  with ``d̂ = d`` the vehicle obeys ``ẍ = a_law`` exactly;
* saturation cannot wind it up either: ``u`` is the command *after* the tilt and thrust limits,
  so a limited vehicle's estimate is still the air's, and the sum ``a_law − d̂`` is limited again.

On the ground the contact force is a "disturbance" the air does not make, so the estimate is
frozen below :data:`AIRBORNE_M` (take-off, touchdown); it is bounded by :data:`MAX_ESTIMATE_MPS2`.
The lag model (first order, ``τ_a`` = 0.13 s, one period of delay) was fitted to the SITL's
backstepping attitude loop (k1..k6 defaults) on a 1 m step at 5 m: it explains the measured
acceleration to 0.08 m/s² RMS; without it the transient of every manoeuvre reads as wind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs.core.gains import ObserverGains

Vector3 = tuple[float, float, float]
ZERO: Vector3 = (0.0, 0.0, 0.0)

AIRBORNE_M = 0.2
"""Height (m, ENU z of the mission frame, whose ground is z = 0) below which the estimate is frozen."""

MAX_ESTIMATE_MPS2 = 3.0
"""Bound on each axis of the estimate (m/s²): 7.8 m/s of steady wind on the SITL's airframe."""

MAX_GAP_S = 0.2
"""A longer gap between samples (or none) restarts the differencing; the estimate is kept."""


@dataclass(frozen=True)
class DisturbanceEstimate:
    """The observer's state after one control step (ENU, SI); the caller hands it to the next step.

    Attributes:
        t_s: time of the step's sample, s (None: no sample yet).
        vel_enu_mps: the velocity measured at that step.
        lag_enu_mps2: the lag model's state ``m`` (what the attitude loop is delivering).
        commands_enu_mps2: the commands ``(u_{k−1}, u_k)`` of the last two steps, after limits.
        estimate_enu_mps2: ``d̂``, the disturbance acceleration.
    """

    t_s: float | None = None
    vel_enu_mps: Vector3 = ZERO
    lag_enu_mps2: Vector3 = ZERO
    commands_enu_mps2: tuple[Vector3, Vector3] = (ZERO, ZERO)
    estimate_enu_mps2: Vector3 = ZERO


def observe(
    previous: DisturbanceEstimate, t_s: float, pos_enu_m: Vector3, vel_enu_mps: Vector3, gains: ObserverGains
) -> DisturbanceEstimate:
    """The estimate at step ``t_s`` from this step's sample (before this step's command is known).

    The returned state still holds the previous commands; :func:`with_command` adds this step's.
    """
    if previous.t_s is None or not 0.0 < t_s - previous.t_s <= MAX_GAP_S:
        return DisturbanceEstimate(
            t_s, vel_enu_mps, previous.lag_enu_mps2, previous.commands_enu_mps2, previous.estimate_enu_mps2
        )
    dt = t_s - previous.t_s
    alpha = 1.0 - math.exp(-dt / gains.lag_s)
    beta = 1.0 - math.exp(-dt / gains.tau_s)
    older = previous.commands_enu_mps2[0]
    lag = tuple(m + alpha * (u - m) for m, u in zip(previous.lag_enu_mps2, older, strict=True))
    estimate, drag = previous.estimate_enu_mps2, 0.5 * gains.drag_per_s
    if pos_enu_m[2] > AIRBORNE_M:
        estimate = tuple(
            _bounded(d + beta * ((v - v0) / dt - 0.5 * (m0 + m) + drag * (v + v0) - d))
            for d, v, v0, m0, m in zip(
                estimate, vel_enu_mps, previous.vel_enu_mps, previous.lag_enu_mps2, lag, strict=True
            )
        )
    return DisturbanceEstimate(t_s, vel_enu_mps, lag, previous.commands_enu_mps2, estimate)  # type: ignore[arg-type]


def with_command(state: DisturbanceEstimate, command_enu_mps2: Vector3) -> DisturbanceEstimate:
    """The state with this step's command (the acceleration its setpoint produces, after limits)."""
    return DisturbanceEstimate(
        state.t_s,
        state.vel_enu_mps,
        state.lag_enu_mps2,
        (state.commands_enu_mps2[1], command_enu_mps2),
        state.estimate_enu_mps2,
    )


def _bounded(value: float) -> float:
    return min(max(value, -MAX_ESTIMATE_MPS2), MAX_ESTIMATE_MPS2)
