"""Sliding-mode formation control (DESIGN.md's corrected Eq. 26–30): consensus error → acceleration.

On the consensus error ``e = x̄ᵈ − x`` (per ENU axis) the surface of Eq. 26 with n = 2 is
``s = ė + λ e``; the command ``a = ẍ̄ᵈ + λ ė + η sat(s/Φ) + k s`` makes (with ``ẍ = a``)
``ṡ = −η sat(s/Φ) − k s``, so ``½ d(s²)/dt ≤ −η |s|`` outside the boundary layer ``|s| > Φ``
(the reaching condition of Eq. 27) and the error decays at ``λ`` once on the surface. Printed
Eq. 29 feeds back only a velocity difference and cannot remove a position error; this form can.
The boundary layer replaces ``sign`` by a saturation to avoid chattering at the control rate.

The law is evaluated on plain floats (:func:`sliding_mode_command`), as the control step needs it
once per vehicle per period on 3-vectors; :func:`sliding_mode_acceleration` is the same on arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.core.gains import FormationGains
from gcs.core.reference import ReferenceSample

FloatArray = NDArray[np.float64]
Vector3 = tuple[float, float, float]


def formation_errors(
    pos_enu_m: ArrayLike, vel_enu_mps: ArrayLike, reference: ReferenceSample
) -> tuple[FloatArray, FloatArray]:
    """Consensus error ``e = x̄ᵈ − x`` (m) and its rate ``ė = v̄ᵈ − ẋ`` (m/s), per ENU axis."""
    return (
        reference.pos_enu_m - np.asarray(pos_enu_m, dtype=float),
        reference.vel_enu_mps - np.asarray(vel_enu_mps, dtype=float),
    )


def sliding_surface(e_m: ArrayLike, e_dot_mps: ArrayLike, gains: FormationGains) -> FloatArray:
    """``s = ė + λ e`` per axis (m/s)."""
    return np.asarray(e_dot_mps, dtype=float) + gains.lam * np.asarray(e_m, dtype=float)


def sliding_mode_command(
    e_m: Vector3, e_dot_mps: Vector3, ref_acc_enu_mps2: Vector3, gains: FormationGains
) -> Vector3:
    """The commanded ENU acceleration (m/s²) from the consensus error and its rate, on plain floats.

    Args:
        e_m: consensus error ``e`` per axis (m).
        e_dot_mps: its rate ``ė`` per axis (m/s).
        ref_acc_enu_mps2: the consensus reference's acceleration ``ẍ̄ᵈ`` (m/s²).
        gains: λ, η, k, Φ.
    """
    return (
        _axis_command(e_m[0], e_dot_mps[0], ref_acc_enu_mps2[0], gains),
        _axis_command(e_m[1], e_dot_mps[1], ref_acc_enu_mps2[1], gains),
        _axis_command(e_m[2], e_dot_mps[2], ref_acc_enu_mps2[2], gains),
    )


def _axis_command(e: float, e_dot: float, ref_acc: float, gains: FormationGains) -> float:
    s = e_dot + gains.lam * e  # the surface of sliding_surface
    return ref_acc + gains.lam * e_dot + gains.eta * min(max(s / gains.phi, -1.0), 1.0) + gains.k * s


def sliding_mode_acceleration(
    pos_enu_m: ArrayLike, vel_enu_mps: ArrayLike, reference: ReferenceSample, gains: FormationGains
) -> FloatArray:
    """Commanded ENU acceleration (m/s², (3,)) driving the vehicle onto its consensus reference."""
    e, e_dot = formation_errors(pos_enu_m, vel_enu_mps, reference)
    acc_ref = np.asarray(reference.acc_enu_mps2, dtype=float)
    return np.array(
        sliding_mode_command(tuple(e.tolist()), tuple(e_dot.tolist()), tuple(acc_ref.tolist()), gains)
    )
