"""Sliding-mode formation control (DESIGN.md's corrected Eq. 26–30): consensus error → acceleration.

On the consensus error ``e = x̄ᵈ − x`` (per ENU axis) the surface of Eq. 26 with n = 2 is
``s = ė + λ e``; the command ``a = ẍ̄ᵈ + λ ė + η sat(s/Φ) + k s`` makes (with ``ẍ = a``)
``ṡ = −η sat(s/Φ) − k s``, so ``½ d(s²)/dt ≤ −η |s|`` outside the boundary layer ``|s| > Φ``
(the reaching condition of Eq. 27) and the error decays at ``λ`` once on the surface. Printed
Eq. 29 feeds back only a velocity difference and cannot remove a position error; this form can.
The boundary layer replaces ``sign`` by a saturation to avoid chattering at the control rate.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.core.gains import FormationGains
from gcs.core.reference import ReferenceSample

FloatArray = NDArray[np.float64]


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


def sliding_mode_acceleration(
    pos_enu_m: ArrayLike, vel_enu_mps: ArrayLike, reference: ReferenceSample, gains: FormationGains
) -> FloatArray:
    """Commanded ENU acceleration (m/s², (3,)) driving the vehicle onto its consensus reference."""
    e, e_dot = formation_errors(pos_enu_m, vel_enu_mps, reference)
    s = sliding_surface(e, e_dot, gains)
    switching = gains.eta * np.clip(s / gains.phi, -1.0, 1.0)
    return reference.acc_enu_mps2 + gains.lam * e_dot + switching + gains.k * s
