"""Stability of the whole swarm's closed loop per topology: a linearised discrete-time model.

Per ENU axis the swarm is linear near its formation (inside the sliding mode's boundary layer, no
limit reached), so one matrix ``A`` maps every vehicle's state at step k to step k + 1 and the
swarm is stable iff its spectral radius ``ρ(A) < 1``. The model is the one the control step flies
(``gcs.core.vehicle_control``), per vehicle ``(x, v, m, u_{k−1}, p)``:

* plant: ``m`` is what the attitude loop delivers of the command, ``m ← m + α (u_{k−1} − m)``
  (first order, τ_a and one period of delay, as ``gcs.core.disturbance`` models it), the
  acceleration over the period is ``½ (m_k + m_{k+1}) − c v`` (linear drag);
* consensus (Eq. 8) on the neighbours' positions and velocities of the same step, the leader form
  for a leader, with the upstream neighbours' published accelerations ``p`` of the previous step
  (one control period old) fed forward;
* the laws: backstepping for a leader, sliding mode for a follower with ``sat(s/Φ) = s/Φ``;
* what a vehicle publishes, ``p``: its command (the correction it adds included) within
  ``correction_hops`` of its leader, the acceleration it fed forward itself farther out.

The disturbance observer is neutral in this model: its own model is the plant's, so its
estimate of a swarm moving on its own is zero. Measured (``tests/unit/gcs/test_stability.py``):
a ring of 9 at the default gains and a relay depth of 4 has ``ρ = 1.0098`` per 20 ms (growth
×1.6 per second, period 1.7 s); the SITL flew it into an antisymmetric ±0.4–0.7 m oscillation of
period ≈ 1.5 s that never decayed. Corrections passed on down both branches of the ring come back
to the vehicles that made them through the positions of the branch's far end, one period late
at every hop; a chain or a complete graph has no such loop. Relaying no correction beyond the
first hop makes every ring, chain and nearest-k graph of 3–16 vehicles stable at the default
gains, but a chain then forms up from scattered starts in 8.6 s instead of 4.5 s, so the relay
depth is scheduled per graph (:func:`stable_relay_depth`): the deepest of 4, 3, 2, 1 whose ``ρ``
is below :data:`MAX_RHO`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse
import scipy.sparse.linalg
from numpy.typing import NDArray

from gcs.core.consensus import CORRECTION_HOPS, leader_hops
from gcs.core.gains import ControlConfig, FormationGains, PositionGains, observer_for
from protocols.thrust_vector import ThrustLimits

if TYPE_CHECKING:
    from protocols.mission import Mission

FloatArray = NDArray[np.float64]
_STATES = 5  # x, v, m, u_{k-1}, p per vehicle
_X, _V, _M, _U, _P = range(_STATES)

_POSITION_GAINS = ("k7", "k8", "k9", "k10", "k11", "k12")
_NOMINAL_THRUST = ThrustLimits(mass_kg=1.0, max_thrust_n=20.0, max_tilt_rad=0.5)  # the model has no limits
_NOMINAL_TAU_S = 0.3  # the observer's estimate time constant: neutral in the model (module docstring)

MAX_RHO = 0.999
"""Largest spectral radius accepted as stable: a mode decaying by at most 0.1 % a period (5 % a
second at 50 Hz) is kept off 1 by this much, for what the linear model leaves out."""


def closed_loop_matrix(
    count: int,
    edges: Iterable[tuple[int, int]],
    leaders: Sequence[int],
    config: ControlConfig,
    period_s: float,
    *,
    vertical: bool = False,
) -> FloatArray:
    """The one-period map ``A`` (5N, 5N) of the swarm's deviations from its formation, one axis.

    Args:
        count: vehicles, indexed 0..count − 1.
        edges: undirected neighbour pairs by index.
        leaders: indices of the vehicles given a reference.
        config: gains and relay depth (``config.correction_hops``).
        period_s: the control period, s.
        vertical: the z axis (k11, k12) instead of a horizontal one (k7, k8; k9, k10 alike).
    """
    edge_list = list(edges)
    table: list[list[int]] = [[] for _ in range(count)]
    for a, b in edge_list:
        table[a].append(b)
        table[b].append(a)
    hops = leader_hops(count, edge_list, leaders)
    observer = config.observer
    lag_s = 0.13 if observer is None else observer.lag_s
    drag = 0.0 if observer is None else observer.drag_per_s
    alpha = 1.0 - math.exp(-period_s / lag_s)
    k_p, k_v = (
        (config.position.k11, config.position.k12) if vertical else (config.position.k7, config.position.k8)
    )
    f = config.formation
    reach = f.k + f.eta / f.phi
    w = config.leader_neighbour_weight
    size = _STATES * count
    a = np.zeros((size, size))

    def at(i: int, state: int) -> int:
        return _STATES * i + state

    for i in range(count):
        e, e_dot, fed = np.zeros(size), np.zeros(size), np.zeros(size)
        leader = i in leaders
        weight = w / (w * len(table[i]) + 1.0) if leader else 1.0 / len(table[i])
        for j in table[i]:
            e[at(j, _X)] += weight
            e_dot[at(j, _V)] += weight
        e[at(i, _X)] -= 1.0
        e_dot[at(i, _V)] -= 1.0
        if leader:
            command = (k_p + k_v) * e_dot + (k_p * k_v + 1.0) * e  # Eq. 24 with r̈ = 0
            published = command
        else:
            upstream = [j for j in table[i] if hops[j] < hops[i]]
            for j in upstream:
                fed[at(j, _P)] += 1.0 / len(upstream)
            command = fed + f.lam * e_dot + reach * (e_dot + f.lam * e)
            published = command if hops[i] < config.correction_hops else fed
        lag = np.zeros(size)
        lag[at(i, _M)], lag[at(i, _U)] = 1.0 - alpha, alpha
        acc = 0.5 * lag
        acc[at(i, _M)] += 0.5
        acc[at(i, _V)] -= drag
        a[at(i, _M)] = lag
        a[at(i, _V)] = period_s * acc
        a[at(i, _V), at(i, _V)] += 1.0
        a[at(i, _X)] = 0.5 * period_s**2 * acc
        a[at(i, _X), at(i, _X)] += 1.0
        a[at(i, _X), at(i, _V)] += period_s
        a[at(i, _U)] = command
        a[at(i, _P)] = published
    return a


def spectral_radius(
    count: int,
    edges: Iterable[tuple[int, int]],
    leaders: Sequence[int],
    config: ControlConfig,
    period_s: float,
) -> tuple[float, float]:
    """``(ρ, period_s)``: the largest eigenvalue modulus over the horizontal and vertical axes, and
    the oscillation period of that mode (s; ``inf`` for a real eigenvalue)."""
    edge_list = list(edges)
    worst, angle = 0.0, 0.0
    for vertical in (False, True):
        values = _largest_eigenvalues(
            closed_loop_matrix(count, edge_list, leaders, config, period_s, vertical=vertical)
        )
        k = int(np.argmax(np.abs(values)))
        if abs(values[k]) > worst:
            worst, angle = float(abs(values[k])), abs(float(np.angle(values[k])))
    return worst, (2.0 * math.pi * period_s / angle if angle > 0.0 else math.inf)


DENSE_UP_TO = 200
"""Matrices up to this size get every eigenvalue (LAPACK); larger ones only the few largest
(ARPACK on the sparse matrix: a 128-vehicle graph's 640 × 640 took seconds dense)."""


def _largest_eigenvalues(a: FloatArray) -> NDArray[np.complex128]:
    if a.shape[0] <= DENSE_UP_TO:
        return np.linalg.eigvals(a)
    return scipy.sparse.linalg.eigs(
        scipy.sparse.csr_matrix(a), k=6, which="LM", return_eigenvectors=False, tol=1e-10
    )


def stable_relay_depth(
    count: int,
    edges: Iterable[tuple[int, int]],
    leaders: Sequence[int],
    config: ControlConfig,
    period_s: float,
) -> tuple[int, float]:
    """The deepest relay of corrections (``CORRECTION_HOPS`` down to 1) stable on this graph, and its ρ.

    When none is below :data:`MAX_RHO` the depth with the least ρ is returned (and
    :func:`stability_problems` says so). Computed once per graph and loop model, whoever asks: every
    agent of a swarm asks the same question, from its own thread, as soon as its preflight is
    done. A 128-vehicle graph costs eigenvalues of 640 × 640 matrices per axis and depth (1.0 s
    for the grid's two depths); asked by 128 agent threads at once, each missing a cache that none
    had filled yet, the grid of ``benchmarks/mission_speed.py`` spent its whole 94 s preflight
    timeout on 128 copies of the same eigenvalues. So the answer is keyed on what the model reads
    (:func:`_loop_model`: not the thrust limits, which differ between ``check``'s nominal vehicle
    and each agent's measured one) and computed under a lock: the others wait for the first and
    take its answer.
    """
    with _DEPTH_LOCK:  # lru_cache alone lets concurrent misses of one key each compute it
        return _shared_relay_depth(count, tuple(edges), tuple(leaders), _loop_model(config), period_s)


_DEPTH_LOCK = threading.Lock()


@functools.lru_cache(maxsize=64)
def _shared_relay_depth(*key: object) -> tuple[int, float]:
    """:func:`_relay_depth` of ``key``, once per key (called under :data:`_DEPTH_LOCK`)."""
    return _relay_depth(*key)


def _loop_model(config: ControlConfig) -> ControlConfig:
    """``config`` reduced to what :func:`closed_loop_matrix` reads (gains, leader weight, the
    observer's lag and drag, the relay depth), so that configs the model cannot tell apart share
    one answer: limits and options take fixed values (the model has no limits)."""
    observer = None if config.observer is None else dataclasses.replace(config.observer, tau_s=_NOMINAL_TAU_S)
    return ControlConfig(
        thrust=_NOMINAL_THRUST,
        position=config.position,
        formation=config.formation,
        leader_neighbour_weight=config.leader_neighbour_weight,
        observer=observer,
        correction_hops=config.correction_hops,
    )


def _relay_depth(
    count: int,
    edge_list: tuple[tuple[int, int], ...],
    leaders: tuple[int, ...],
    config: ControlConfig,
    period_s: float,
) -> tuple[int, float]:
    best = (CORRECTION_HOPS, math.inf)
    for depth in range(CORRECTION_HOPS, 0, -1):
        rho, _ = spectral_radius(
            count, edge_list, leaders, dataclasses.replace(config, correction_hops=depth), period_s
        )
        if rho < MAX_RHO:
            return depth, rho
        if rho < best[1]:
            best = (depth, rho)
    return best


def _mission_graph(mission: Mission) -> tuple[int, list[tuple[int, int]], list[int]]:
    ids = list(mission.system_ids())
    index = {sysid: i for i, sysid in enumerate(ids)}
    edges = [(index[a], index[b]) for a, b in mission.edges()]
    return len(ids), edges, [index[sysid] for sysid in mission.leader_ids()]


def scheduled_for(mission: Mission, config: ControlConfig) -> ControlConfig:
    """``config`` with the relay depth scheduled for the mission's topology (:func:`stable_relay_depth`)."""
    count, edges, leaders = _mission_graph(mission)
    if count < 2 or not leaders:
        return config
    depth, _ = stable_relay_depth(count, edges, leaders, config, mission.timing.control_period_us * 1e-6)
    return dataclasses.replace(config, correction_hops=depth)


def stability_problems(mission: Mission) -> list[str]:
    """Why the mission's topology and gains make an unstable swarm, with the computed margin; [] if stable.

    Judged on the mission's own topology at the relay depth the agents fly it with
    (:func:`scheduled_for`), with the mission's gains and control period. Epochs that an obstacle
    plan gives other graphs are not judged here.
    """
    count, edges, leaders = _mission_graph(mission)
    if count < 2 or not leaders:
        return []
    period_s = mission.timing.control_period_us * 1e-6
    formation, position = mission.gains.formation, mission.gains.position
    config = ControlConfig(
        thrust=_NOMINAL_THRUST,
        position=PositionGains(**{name: getattr(position, name) for name in _POSITION_GAINS}),
        formation=FormationGains(
            lam=formation.lambda_per_s, eta=formation.eta_mps2, k=formation.k_per_s, phi=formation.phi_mps
        ),
        observer=observer_for(mission.gains.disturbance_tau_s),
    )
    depth, rho = stable_relay_depth(count, edges, leaders, config, period_s)
    if rho < MAX_RHO:
        return []
    _, oscillation_s = spectral_radius(
        count, edges, leaders, dataclasses.replace(config, correction_hops=depth), period_s
    )
    growth = rho ** (1.0 / period_s)
    return [
        f"topology: {mission.topology.kind} with these gains is unstable in closed loop: spectral radius "
        f"{rho:.4f} per {period_s * 1e3:g} ms control period (needs < {MAX_RHO}), an oscillation of period "
        f"{oscillation_s:.1f} s growing x{growth:.2f} a second; use a denser "
        f"topology (nearest_k with a larger k, complete) or softer gains.formation (lambda_per_s, k_per_s)"
    ]
