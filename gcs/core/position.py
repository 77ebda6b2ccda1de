"""Position backstepping of Eq. 24 (DESIGN.md's corrected form): reference → commanded acceleration.

Per ENU axis, with the error definitions of Eq. 14 (``e_p`` = e7, e9, e11; ``e_v`` = e8, e10, e12)

    e_p = x_d − x,        e_v = ẋ_d − ẋ + k_p e_p,
    a   = ẍ_d + k_p (−k_p e_p + e_v) + k_v e_v + e_p.

With ``ẍ = a`` this gives ``ė_p = e_v − k_p e_p`` and ``ė_v = −k_v e_v − e_p``, so the Lyapunov
function of Eq. 15, ``V = ½ e_p² + ½ e_v²``, obeys ``V̇ = −k_p e_p² − k_v e_v² ≤ 0``. Eq. 24's
``Ux = (m/U1)(…)`` and ``U1 = m/(cφ cθ)(g + …)`` are this acceleration, divided by the thrust per
unit mass; the inversion to attitude and thrust is ``protocols.thrust_vector``'s, done by the caller.

The law is evaluated on plain floats (:func:`backstepping_command`): the control step runs it once
per vehicle per period on 3-vectors, where numpy's per-call overhead would cost more than the
arithmetic. :func:`backstepping_acceleration` is the same law on arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.core.gains import PositionGains
from gcs.core.reference import ReferenceSample

FloatArray = NDArray[np.float64]
Vector3 = tuple[float, float, float]


def backstepping_errors(
    pos_enu_m: ArrayLike, vel_enu_mps: ArrayLike, reference: ReferenceSample, gains: PositionGains
) -> tuple[FloatArray, FloatArray]:
    """The errors of Eq. 14 per ENU axis: ``(e_p, e_v)``, in m and m/s, shapes (3,)."""
    e_pos = reference.pos_enu_m - np.asarray(pos_enu_m, dtype=float)
    e_vel = reference.vel_enu_mps - np.asarray(vel_enu_mps, dtype=float) + gains.position_gains() * e_pos
    return e_pos, e_vel


def backstepping_lyapunov(e_pos: ArrayLike, e_vel: ArrayLike) -> FloatArray:
    """Eq. 15's ``V = ½ e_p² + ½ e_v²`` per ENU axis (x: V8, y: V10, z: V12)."""
    return 0.5 * np.square(np.asarray(e_pos, dtype=float)) + 0.5 * np.square(np.asarray(e_vel, dtype=float))


def backstepping_command(
    e_pos_m: Vector3, e_rate_mps: Vector3, ref_acc_enu_mps2: Vector3, gains: PositionGains
) -> Vector3:
    """Eq. 24 per ENU axis on plain floats: the commanded acceleration (m/s²).

    Args:
        e_pos_m: position error ``x_d − x`` per axis (m).
        e_rate_mps: velocity difference ``ẋ_d − ẋ`` per axis (m/s); ``e_v`` adds ``k_p e_p`` to it.
        ref_acc_enu_mps2: the reference acceleration ``ẍ_d`` (m/s²).
        gains: k7..k12.
    """
    (kx, kvx), (ky, kvy), (kz, kvz) = gains.axis_gains()
    return (
        _axis_command(e_pos_m[0], e_rate_mps[0], ref_acc_enu_mps2[0], kx, kvx),
        _axis_command(e_pos_m[1], e_rate_mps[1], ref_acc_enu_mps2[1], ky, kvy),
        _axis_command(e_pos_m[2], e_rate_mps[2], ref_acc_enu_mps2[2], kz, kvz),
    )


def _axis_command(e_p: float, e_rate: float, ref_acc: float, k_p: float, k_v: float) -> float:
    e_v = e_rate + k_p * e_p
    return ref_acc + k_p * (e_v - k_p * e_p) + k_v * e_v + e_p


def backstepping_acceleration(
    pos_enu_m: ArrayLike, vel_enu_mps: ArrayLike, reference: ReferenceSample, gains: PositionGains
) -> FloatArray:
    """Commanded ENU acceleration (m/s², (3,)) that makes the vehicle track ``reference`` (Eq. 24)."""
    e_pos = np.asarray(reference.pos_enu_m, dtype=float) - np.asarray(pos_enu_m, dtype=float)
    e_rate = np.asarray(reference.vel_enu_mps, dtype=float) - np.asarray(vel_enu_mps, dtype=float)
    acc_ref = np.asarray(reference.acc_enu_mps2, dtype=float)
    return np.array(
        backstepping_command(tuple(e_pos.tolist()), tuple(e_rate.tolist()), tuple(acc_ref.tolist()), gains)
    )
