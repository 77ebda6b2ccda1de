"""Refuse a mission whose take-off brings two vehicles closer than ``safety.min_separation_m``.

At the start every follower flies from where it stands to its first slot (the leader's reference
plus the first epoch's offset, turned as the flight turns it), while the leader starts on its own
reference. The model: the formation law feeds the slots' motion forward, so every follower's error
obeys the same dynamics and decays by one profile σ(t) from 1 to 0 (:func:`error_profile`), and a
follower is at ``r(t) + o_i(t) + e_i(0)·σ(t)`` with ``e_i(0)`` its start minus its first slot (the
leader's e is 0). Two vehicles' relative position is then ``o_i(t) − o_j(t) + (e_i(0) − e_j(0))·σ(t)``:
with fixed offsets, the segment from their starts' difference to their slots' difference, so take-off
lines that cross are caught. Tilt saturation and sparse graphs bend the tracks a little; the
verdict judges what was flown. (Starts closer than the
minimum are refused by the mission's own validation.)

A user who places two vehicles so that their take-off paths cross gets their names and the
distance before anything flies: the 6-vehicle grid of the user missions, with its second column
on the wrong side, collided 0.9 s after the start while ``check`` said ok.
"""

from __future__ import annotations

import numpy as np

from gcs.core.plan import Plan
from gcs.flight.program import FlightProgram
from gcs.flight.switching import mission_plan
from protocols.errors import UserError
from protocols.mission import Mission

# The error profile is sampled this finely, until it has fallen below _SETTLED of its start.
_SAMPLE_S = 0.05
_SETTLED = 1e-3


def error_profile(lam_per_s: float, k_per_s: float, t_s: np.ndarray) -> np.ndarray:
    """σ(t): the fraction of a follower's initial error left at ``t_s`` under the formation law
    from rest, off the boundary layer (ṡ = −k s on the surface s = ė + λ e): the solution of
    ė + λ e = λ e₀ e^(−k t), falling monotonically from 1 to 0."""
    if abs(lam_per_s - k_per_s) < 1e-9:
        return (1.0 + lam_per_s * t_s) * np.exp(-lam_per_s * t_s)
    ratio = lam_per_s / (lam_per_s - k_per_s)
    return ratio * np.exp(-k_per_s * t_s) + (1.0 - ratio) * np.exp(-lam_per_s * t_s)


def takeoff_tracks(mission: Mission, plan: Plan | None) -> tuple[list[int], np.ndarray]:
    """Each vehicle's modelled position relative to the leader's reference from the start on:
    the system ids and an array (vehicles, samples, 3) of ``o_i(t) + e_i(0)·σ(t)``."""
    program = FlightProgram.build(mission, plan, start_t_us=0)
    number = program.first_epoch
    gains = mission.gains.formation
    lam, k = gains.lambda_per_s, gains.k_per_s
    horizon_s = 1.0
    while error_profile(lam, k, np.array([horizon_s]))[0] > _SETTLED:
        horizon_s *= 2.0
    times_s = np.arange(0.0, horizon_s + _SAMPLE_S, _SAMPLE_S)
    sigma = error_profile(lam, k, times_s)
    ids = list(mission.system_ids())
    fixed = program.epoch(number).offsets_enu_m
    offsets = np.empty((len(ids), times_s.size, 3))
    for n, t_s in enumerate(times_s):
        moving = program.offsets_at(number, program.flight.start_t_us + round(t_s * 1e6))
        now = fixed if moving is None else moving.offsets_m
        offsets[:, n] = [now[sysid] for sysid in ids]
    leader = np.asarray(mission.vehicle(mission.leader_ids()[0]).initial_position_m, dtype=float)
    starts = np.array([mission.vehicle(s).initial_position_m for s in ids], dtype=float) - leader
    errors = starts - offsets[:, 0]  # e_i(0): where each stands against its first slot
    return ids, offsets + errors[:, None, :] * sigma[None, :, None]


def takeoff_problems(mission: Mission, plan: Plan | None) -> list[str]:
    """Every pair whose modelled take-off comes closer than the minimum separation, closest first."""
    minimum = mission.safety.min_separation_m
    ids, tracks = takeoff_tracks(mission, plan)
    found: list[tuple[float, str]] = []
    for i in range(len(ids) - 1):
        gaps = np.linalg.norm(tracks[i + 1 :] - tracks[i], axis=-1)  # (others, samples)
        for k in np.flatnonzero(gaps.min(axis=1) < minimum):
            a, b = mission.vehicle(ids[i]), mission.vehicle(ids[i + 1 + k])
            closest = float(gaps[k].min())
            found.append(
                (
                    closest,
                    f"vehicles {a.name} and {b.name}: their take-off paths to their first slots come "
                    f"{closest:.2f} m apart, below "
                    f"safety.min_separation_m {minimum:g} m (move their initial_position_m so that "
                    "each stands near its slot and their paths to the slots do not cross)",
                )
            )
    return [sentence for _, sentence in sorted(found)]


def checked_plan(mission: Mission, source: str = "the mission") -> Plan | None:
    """The mission's obstacle plan (None without obstacles) once its take-off is known to be safe:
    what ``check``, the service and ``run`` ask before anything flies.

    Raises:
        UserError: the planner found no feasible path, or take-off pairs come too close (every
            pair named with its closest approach and the fix).
    """
    plan = mission_plan(mission, source)
    problems = takeoff_problems(mission, plan)
    if problems:
        raise UserError(f"{source}: take-off: " + "; ".join(problems))
    return plan
