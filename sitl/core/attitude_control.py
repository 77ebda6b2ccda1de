"""The onboard attitude controller: the paper's backstepping law (Eq. 14–23), all vehicles at once.

Per axis (roll shown; pitch uses k3, k4, b2 and yaw k5, k6, b3), with DESIGN.md's corrections:

    e1 = φd − φ                     e2 = φ̇d − φ̇ + k1 e1
    U2 = (1/b1) (−a1 θ̇ψ̇ − a2 θ̇Ω + φ̈d + k1 (−k1 e1 + e2) + k2 e2 + e1)

which gives ``V̇ = −k1 e1² − k2 e2²`` and the linear error dynamics
``ë1 + (k1 + k2) ė1 + (k1 k2 + 1) e1 = 0``. The setpoint's derivatives φ̇d, φ̈d are taken as zero
(SET_ATTITUDE_TARGET carries an attitude, the body-rate fields are ignored), so substituting e2
the law is exactly ``U2 = (1/b1) ((1 + k1 k2) e1 − (k1 + k2) φ̇ − a1 θ̇ψ̇ − a2 θ̇Ω)``, which is the
form computed (fewer array operations, same numbers). The yaw error is wrapped to [−π, π) so the
vehicle turns the short way; Ω is the rotor speeds' gyroscopic sum at the start of the step.
The collective thrust u1 is passed through unchanged.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from protocols.frames import wrap_angle
from sitl.core.dynamics import ANGLE_RATES, ANGLES, ModelConstants, Workspace, coupling_acceleration
from sitl.core.params import AutopilotParams

FloatArray = NDArray[np.float64]


class BacksteppingAttitude:
    """Eq. 23 for roll, pitch and yaw of N vehicles with one set of gains."""

    def __init__(self, gains: AutopilotParams, constants: ModelConstants, count: int) -> None:
        """Take the gains k1..k6 (1/s), the model coefficients the law cancels, and N."""
        k_odd = np.array([[gains.k1], [gains.k3], [gains.k5]])
        k_even = np.array([[gains.k2], [gains.k4], [gains.k6]])
        self._angle_gain = (1.0 + k_odd * k_even) / constants.b
        self._rate_gain = (k_odd + k_even) / constants.b
        self._inverse_b = 1.0 / constants.b
        self._constants = constants
        self._work = Workspace(count)
        self._coupling = np.empty((3, count))

    def forces(
        self, state: FloatArray, euler_d_rad: FloatArray, thrust_n: FloatArray, gyro_omega: FloatArray
    ) -> FloatArray:
        """The commanded ``[u1, U2, U3, U4]`` (4, N): thrust in N, U2, U3 in N, U4 in N·m.

        Args:
            state: (12, N) model state.
            euler_d_rad: (3, N) attitude setpoint [φd, θd, ψd], paper frame, rad.
            thrust_n: (N,) collective thrust setpoint, N.
            gyro_omega: (3, N) [a2 Ω, a4 Ω, 0] from the current rotor speeds (see StepInputs).
        """
        error = euler_d_rad - state[ANGLES]
        error[2] = wrap_angle(error[2])
        coupling = coupling_acceleration(state, gyro_omega, self._constants, self._coupling, self._work)
        coupling *= self._inverse_b
        result = np.empty((4, state.shape[1]))
        result[0] = thrust_n
        torques = result[1:]
        np.multiply(self._angle_gain, error, out=torques)
        torques -= self._rate_gain * state[ANGLE_RATES]
        torques -= coupling
        return result
