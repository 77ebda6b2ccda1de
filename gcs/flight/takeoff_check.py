"""Refuse a mission whose take-off brings two vehicles closer than ``safety.min_separation_m``.

At the start every follower flies from where it stands to its first slot (the leader's reference
plus the first epoch's offset, turned as the flight turns it), while the leader starts on its own
reference. How it gets there depends on more than the two vehicles: on a sparse graph a
follower's reference is built from its neighbours, who are moving too, and the tilt limit bounds
every approach. So the check flies the take-off in a model (:func:`takeoff_tracks`): the swarm's
own control step on point masses whose acceleration follows the command through the vehicle's
attitude loop, and refuses any pair whose modelled tracks come closer than
``safety.min_separation_m``. Against the real path (SITL, lockstep), on missions from the test
generator, before the attitude loop was modelled: a 13-vehicle ring that collided 1.57 s after the
start came 0.10 m apart at 1.44 s in the model; pairs flown at 0.49, 0.59 and 1.33 m were modelled
at 0.63, 0.60 and 1.35 m, and generator seed 9's pair flown at 1.28 m (below its 1.4 m minimum)
at 1.47 m, so check accepted a take-off that broke the minimum. With the attitude loop the model
gives 1.33 m there (1.40 m with a loop twice as fast, 1.26 m with one two-thirds as fast): the
vehicles lean into every change of the command over a few tenths of a second, and a follower that
turns away from its neighbour late comes nearer than a point mass would. The verdict still judges
what was flown. (Starts closer than the minimum are refused by the mission's own
validation.)

A user who places two vehicles so that their take-off paths cross gets their names and the
distance before anything flies: the 6-vehicle grid of the user missions, with its second column
on the wrong side, collided 0.9 s after the start while ``check`` said ok.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gcs.core.gains import ControlConfig
from gcs.core.plan import Plan
from gcs.core.vehicle_control import NeighbourInput, control_step
from gcs.flight.plan import control_config, leader_hops_of
from gcs.flight.program import FlightProgram
from gcs.flight.switching import MovingOffsets
from protocols.mission import Mission

Vector3 = tuple[float, float, float]

# The model flies this long at most, and stops once every follower is this near its slot.
_HORIZON_S = 12.0
_FORMED_M = 0.05
# The attitude loop the modelled acceleration follows the command through: two first-order lags of
# 1/omega each (critically damped, natural frequency omega). 15 rad/s is the built-in SITL's
# designed loop (k = 15: a 0.2 rad step settles in 0.39 s, tests/unit/sitl/test_attitude_control.py),
# its lag 2/omega = 0.13 s close to ArduPilot Copter's default ATC_INPUT_TC of 0.15 s.
_ATTITUDE_OMEGA_RAD_S = 15.0
# A vehicle whose mass or thrust the mission leaves to the autopilot's parameters is modelled with
# this thrust-to-weight ratio: the mission's tilt limit then bounds its acceleration, as in flight.
_THRUST_TO_WEIGHT = 2.0
_GRAVITY_MPS2 = 9.81


def _config(mission: Mission, sysid: int) -> ControlConfig:
    """A vehicle's control configuration (its relay depth comes from the graph's shared answer,
    :func:`gcs.core.stability.stable_relay_depth`, so one per vehicle costs nothing more)."""
    model = mission.model_of(sysid)
    mass_kg = model.mass_kg if model.mass_kg is not None else 1.0
    thrust_n = (
        model.max_thrust_n if model.max_thrust_n is not None else _THRUST_TO_WEIGHT * mass_kg * _GRAVITY_MPS2
    )
    return control_config(mission, mass_kg, thrust_n)


@dataclass
class _PointMasses:
    """The modelled swarm's state: positions, velocities and published accelerations, by sysid."""

    pos: dict[int, np.ndarray]
    vel: dict[int, np.ndarray]
    published: dict[int, np.ndarray]
    hops: dict[int, int]

    def neighbour(
        self, own: int, sysid: int, offsets: Mapping[int, Vector3], moving: MovingOffsets | None
    ) -> NeighbourInput:
        """Neighbour ``sysid`` as ``own``'s control step takes it; moving slots add their relative
        rates (what the agents' neighbour input does, so a moving slot is tracked without lag)."""
        v, a = self.vel[sysid], self.published[sysid]
        if moving is not None:
            v = v + np.subtract(moving.rates_mps[own], moving.rates_mps[sysid])
            a = a + np.subtract(moving.curvatures_mps2[own], moving.curvatures_mps2[sysid])
        return NeighbourInput(self.pos[sysid], v, a, offsets[sysid], self.hops[sysid] < self.hops[own])


def takeoff_tracks(mission: Mission, plan: Plan | None) -> tuple[list[int], np.ndarray]:
    """Each vehicle's modelled position from the start step until the formation has formed.

    The swarm's own control step (:func:`gcs.core.vehicle_control.control_step`: consensus on the
    first epoch's graph, the laws, relays and limits, offsets as the flight moves them) on point
    masses, in lockstep as the agents exchange states, whose acceleration follows the command of the
    period before through the attitude loop (:data:`_ATTITUDE_OMEGA_RAD_S`). No wind.

    Returns:
        The system ids, and positions (vehicles, steps, 3) ENU metres, one row per control period.
    """
    program = FlightProgram.build(mission, plan, start_t_us=0)
    number = program.first_epoch
    epoch = program.epoch(number)
    ids = sorted(epoch.team_of)
    configs = {sysid: _config(mission, sysid) for sysid in ids}
    leaders = program.pinned(epoch)
    hops = leader_hops_of(epoch, leaders)
    neighbours = {sysid: sorted({b for a, b in epoch.edges if a == sysid}) for sysid in ids}
    period_us = mission.timing.control_period_us
    dt_s = period_us * 1e-6
    swarm = _PointMasses(
        pos={s: np.asarray(mission.vehicle(s).initial_position_m, dtype=float) for s in ids},
        vel={s: np.zeros(3) for s in ids},
        published={s: np.zeros(3) for s in ids},
        hops=hops,
    )
    pos, vel = swarm.pos, swarm.vel
    ground_m = {s: float(p[2]) for s, p in pos.items()}
    flying = {s: np.zeros(3) for s in ids}  # the acceleration commanded last period, flown now
    leaning = {s: np.zeros(3) for s in ids}  # the attitude loop's first lag
    achieved = {s: np.zeros(3) for s in ids}  # its second: the acceleration the vehicle flies
    keep = float(np.exp(-_ATTITUDE_OMEGA_RAD_S * dt_s))  # each lag's share of its past per period
    tracks = []
    t_us = program.flight.start_t_us
    for _ in range(round(_HORIZON_S / dt_s)):
        tracks.append([pos[s].copy() for s in ids])
        moving = program.offsets_at(number, t_us)
        offsets = epoch.offsets_enu_m if moving is None else moving.offsets_m
        outputs = {}
        for s in ids:
            inputs = [swarm.neighbour(s, n, offsets, moving) for n in neighbours[s]]
            reference = program.pinned_reference(epoch, s, t_us)
            outputs[s] = control_step(
                pos[s], vel[s], offsets[s], inputs, reference, config=configs[s], hops_to_leader=hops[s]
            )
        formed = True
        for s in ids:
            leaning[s] = keep * leaning[s] + (1.0 - keep) * flying[s]
            achieved[s] = keep * achieved[s] + (1.0 - keep) * leaning[s]
            vel[s] = vel[s] + achieved[s] * dt_s
            pos[s] = pos[s] + vel[s] * dt_s
            if pos[s][2] < ground_m[s]:  # resting on the ground until the thrust lifts it
                pos[s][2], vel[s][2] = ground_m[s], max(vel[s][2], 0.0)
            flying[s] = outputs[s].acc_cmd_enu_mps2
            swarm.published[s] = outputs[s].feed_forward_enu_mps2
            target = outputs[s].target.pos_enu_m
            formed = formed and float(np.linalg.norm(np.subtract(target, pos[s]))) < _FORMED_M
        t_us += period_us
        if formed:
            break
    return ids, np.array(tracks).transpose(1, 0, 2)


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
