"""Tuning of the GCS control laws: the paper's gains (k7..k12; λ, η, k, Φ) and the command limits.

Frozen dataclasses with the defaults tuned in ``tests/unit/gcs/test_closed_loop.py`` on the SITL's
own dynamics at a 50 Hz zero-order-hold control period. The mission schema carries the same fields;
the agent builds these objects from it. Invalid values raise ``ValueError`` (the mission schema is
where a person's file is checked and named).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from protocols.thrust_vector import ThrustLimits

FloatArray = NDArray[np.float64]


def _require_positive(instance: object) -> None:
    for field in fields(instance):  # type: ignore[arg-type]
        value = getattr(instance, field.name)
        if not (isinstance(value, int | float) and np.isfinite(value) and value > 0.0):
            raise ValueError(f"{type(instance).__name__}.{field.name} must be a positive number, got {value}")


@dataclass(frozen=True)
class PositionGains:
    """Backstepping gains of Eq. 24 (paper names), all in 1/s and positive.

    Per axis the closed loop of the error ``e = x_d − x`` is ``ë + (k_p + k_v) ė + (1 + k_p k_v) e = 0``
    (``k_p`` = k7, k9, k11; ``k_v`` = k8, k10, k12), so ``ω_n = √(1 + k_p k_v)`` and
    ``ζ = (k_p + k_v) / (2 ω_n)``. The defaults give ω_n ≈ 3.2 rad/s, ζ ≈ 1 horizontally and a stiffer
    vertical loop.

    Attributes:
        k7: x position-error gain.
        k8: x velocity-error gain.
        k9: y position-error gain.
        k10: y velocity-error gain.
        k11: z position-error gain.
        k12: z velocity-error gain.
    """

    k7: float = 2.0
    k8: float = 4.5
    k9: float = 2.0
    k10: float = 4.5
    k11: float = 2.5
    k12: float = 5.0

    def __post_init__(self) -> None:
        _require_positive(self)

    def position_gains(self) -> FloatArray:
        """``[k7, k9, k11]``: the gains on the position errors e7, e9, e11 (1/s), per ENU axis."""
        return np.array([self.k7, self.k9, self.k11])

    def velocity_gains(self) -> FloatArray:
        """``[k8, k10, k12]``: the gains on the velocity errors e8, e10, e12 (1/s), per ENU axis."""
        return np.array([self.k8, self.k10, self.k12])

    def axis_gains(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        """``((k7, k8), (k9, k10), (k11, k12))``: (position, velocity) gains per ENU axis, as floats."""
        return ((self.k7, self.k8), (self.k9, self.k10), (self.k11, self.k12))


@dataclass(frozen=True)
class FormationGains:
    """Sliding-mode formation gains (DESIGN.md's corrected Eq. 26–30), all positive.

    With ``s = ė + λ e`` and ``a = ẍ̄ᵈ + λ ė + η sat(s/Φ) + k s`` the surface obeys
    ``ṡ = −η sat(s/Φ) − k s``: outside the boundary layer ``s ṡ ≤ −η |s|`` (reaching condition of
    Eq. 27), inside it ``s`` decays at ``k + η/Φ`` and the error ``e`` at ``λ`` on the surface.

    Attributes:
        lam: λ, slope of the sliding surface (1/s): the error's decay rate once on the surface.
        eta: η, switching gain (m/s²): the least rate at which ``|s|`` shrinks outside the layer.
        k: proportional reaching gain on ``s`` (1/s).
        phi: Φ, boundary-layer half width on ``s`` (m/s), against chattering of the sign term.
    """

    lam: float = 2.5
    eta: float = 0.5
    k: float = 3.0
    phi: float = 0.5

    def __post_init__(self) -> None:
        _require_positive(self)


@dataclass(frozen=True)
class AccelerationLimits:
    """Bounds on the commanded ENU acceleration, applied before the attitude/thrust inversion.

    The inversion (``protocols.thrust_vector``) limits tilt and thrust; these bounds keep the
    command inside what the attitude loop follows well, so the acceleration published to the
    neighbours for feed-forward is the one the vehicle really flies.

    Attributes:
        horizontal_mps2: the largest horizontal acceleration magnitude (m/s²).
        up_mps2: the largest upward acceleration (m/s²).
        down_mps2: the largest downward acceleration, as a positive number (m/s²).
    """

    horizontal_mps2: float = 5.0
    up_mps2: float = 5.0
    down_mps2: float = 4.0

    def __post_init__(self) -> None:
        _require_positive(self)


@dataclass(frozen=True)
class ObserverGains:
    """Time constants of the observer, both positive (s); see ``gcs.core.disturbance``.

    Attributes:
        tau_s: τ, the estimate's time constant: it follows a change of wind within ~3τ. Shorter
            follows gusts better and lets more of the lag model's error through.
        lag_s: τ_a, the attitude loop's lag as the observer models it.
        drag_per_s: c, the airframe's linear drag over its mass (1/s); the default is the SITL's
            (0.1 N per m/s on 0.26 kg). A wrong value leaves ``(c − ĉ) v`` in the estimate, which
            then lags the vehicle's speed changes by τ, as with no drag model at all.
    """

    tau_s: float = 0.3
    lag_s: float = 0.13
    drag_per_s: float = 0.1 / 0.26

    def __post_init__(self) -> None:
        _require_positive(self)


def observer_for(tau_s: float) -> ObserverGains | None:
    """The observer of a mission's ``gains.disturbance_tau_s``: none at 0, where the mission turns
    it off (the flight's control law and the stability check must both see the same choice)."""
    return ObserverGains(tau_s=tau_s) if tau_s > 0.0 else None


@dataclass(frozen=True)
class ControlConfig:
    """Everything a vehicle's control step needs besides states: gains, limits and options.

    Attributes:
        position: leader backstepping gains (Eq. 24).
        formation: follower sliding-mode gains.
        acceleration: bounds on the commanded acceleration.
        thrust: mass, thrust and tilt limits of the inversion (from the vehicle's parameters).
        leader_neighbour_weight: weight ``w`` in [0, 1] of a leader's neighbours in the leader form
            of Eq. 8, ``x̄ = (w Σⱼ(xⱼ + dᵢⱼ) + r + dᵢ₀) / (w |Nᵢ| + 1)``. ``w = 1`` is the paper's
            "leaders can be affected by followers" and ``w = 0`` makes the leader track ``r`` alone.
            The pinning to ``r`` is ``1 / (w |Nᵢ| + 1)``, so a large ``w`` multiplies the leader's
            path error under any common disturbance: on S2 (complete graph of four) the leader's
            worst deviation from ``r`` in the gust was 0.06 m at w = 0, 0.12 m at w = 0.25 and
            0.28 m at w = 1, with the same formation errors (0.035, 0.064 and 0.159 m with the
            disturbance observer, ``swarm_harness``). The default 0.25 keeps the paper's
            coupling (the leader leans towards a lagging formation) at a small path cost.
        rotate_offsets_with_heading: rotate formation-frame offsets by the formation heading (Eq. 25)
            instead of reading them as ENU offsets.
        observer: time constants of the disturbance observer whose estimate both laws subtract
            (``gcs.core.disturbance``); None turns it off (no integral action).
        correction_hops: followers fewer hops than this from their leader pass their own
            correction on in the acceleration they publish (``gcs.core.consensus``), 1 to 4; the
            agents schedule it per graph (``gcs.core.stability.scheduled_for``).
    """

    thrust: ThrustLimits
    position: PositionGains = PositionGains()
    formation: FormationGains = FormationGains()
    acceleration: AccelerationLimits = AccelerationLimits()
    leader_neighbour_weight: float = 0.25
    rotate_offsets_with_heading: bool = False
    observer: ObserverGains | None = ObserverGains()
    correction_hops: int = 4

    def __post_init__(self) -> None:
        if not 1 <= self.correction_hops <= 4:
            raise ValueError(f"ControlConfig.correction_hops must be 1 to 4, got {self.correction_hops}")
        if not 0.0 <= self.leader_neighbour_weight <= 1.0:
            raise ValueError(
                f"ControlConfig.leader_neighbour_weight must be in [0, 1], got {self.leader_neighbour_weight}"
            )
