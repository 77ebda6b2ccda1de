"""A vehicle's hold: what it flies once an unmapped obstacle has blocked the swarm's flight.

Every agent holds from the hold epoch's step (:mod:`gcs.flight.replan`): it switches no more formations
and keeps the epoch's offsets; a team leader brakes its reference to rest
(:class:`gcs.core.braking.BrakingReference`). After ``safety.hold_s`` in the air the flight goes on
with the re-planned program when there is one. Otherwise the swarm descends in formation, the
team leaders along a vertical reference at the mission's descent speed and the followers in their
slots around them, still under lockstep (so the landing is as fast as the rest of the run and
replays exactly); once the descent is over the agent switches to LAND, which finds the vehicle on
the ground.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.core.braking import BrakingReference
from gcs.core.reference import LeaderReference, ReferenceSample
from gcs.flight.plan import SETTLE_ON_GROUND_S, reference_profile, whole_step
from gcs.flight.program import FlightProgram
from protocols.mission import Mission

Offsets = dict[int, tuple[float, float, float]]


@dataclass(frozen=True)
class Hold:
    """A hold in force (module docstring); build with :meth:`begin`.

    Attributes:
        t_us: the step the hold began at.
        resume_t_us: the step the hold ends at: the re-planned flight or the descent begins.
        land_t_us: the step this vehicle switches to LAND when there is no re-plan.
        offsets_m: the offsets in force when it began, now fixed.
        braking: the reference braking to rest (team leaders only).
        descent: the vertical descent from where braking ended (team leaders only).
        replanned: the program flown after the hold, or None (the swarm lands).
        reason: the sentence for the report.
        detected: this vehicle saw the obstacle itself (rather than a holding neighbour).
        heading_rad: the formation frame's heading the vehicle faces while it holds, or None
            (the mission's yaw: the formation does not turn with the path).
    """

    t_us: int
    resume_t_us: int
    land_t_us: int
    offsets_m: Offsets
    braking: BrakingReference | None
    descent: LeaderReference | None
    replanned: FlightProgram | None
    reason: str
    detected: bool
    heading_rad: float | None = None

    @classmethod
    def begin(
        cls,
        mission: Mission,
        t_us: int,
        *,
        pos_enu_m: np.ndarray,
        offsets_m: Offsets,
        reference: ReferenceSample | None,
        replanned: FlightProgram | str,
        cause: str,
        detected: bool,
        hold_s: float | None = None,
        heading_rad: float | None = None,
    ) -> Hold:
        """Hold from step ``t_us`` (module docstring).

        Args:
            mission: the validated mission (hold time, speeds, control period).
            t_us: the step the hold begins at.
            pos_enu_m: the vehicle's measured position: a follower times its own descent from it.
            offsets_m: the offsets in force at ``t_us``.
            reference: this vehicle's reference at ``t_us`` if it leads a team, else None.
            replanned: the program after the hold (:func:`gcs.flight.replan.replan`), or why there is
                none, as the report says it ("no re-plan: …").
            cause: what made it hold, for the report.
            detected: this vehicle's own sighting caused the hold.
            hold_s: how long it holds before the re-plan or the descent; None: ``safety.hold_s``.
            heading_rad: the heading it faces (``rotate_with_heading``), or None.
        """
        profile = reference_profile(mission)
        period_us = mission.timing.control_period_us
        hold_s = mission.safety.hold_s if hold_s is None else hold_s
        resume_t_us = cls.resume_step(mission, t_us, hold_s)
        braking = (
            None
            if reference is None
            else BrakingReference.from_sample(reference, t_us / 1e6, profile.max_acc_mps2)
        )
        top = braking.rest_pos_enu_m if braking is not None else np.asarray(pos_enu_m, dtype=float)
        descent = LeaderReference(top, np.zeros((0, 3)), profile, t0_s=resume_t_us / 1e6, land_altitude_m=0.0)
        land_t_us = whole_step(descent.end_s + SETTLE_ON_GROUND_S, period_us)
        then = (
            "then flew on, re-planned"
            if isinstance(replanned, FlightProgram)
            else f"then landed where it was ({replanned})"
        )
        return cls(
            t_us,
            resume_t_us,
            land_t_us,
            dict(offsets_m),
            braking,
            descent if braking else None,
            replanned if isinstance(replanned, FlightProgram) else None,
            f"{cause}; held at t={t_us / 1e6:.2f} s for {hold_s:g} s, {then}",
            detected,
            heading_rad,
        )

    @staticmethod
    def resume_step(mission: Mission, t_us: int, hold_s: float | None = None) -> int:
        """The step a hold begun at ``t_us`` ends at: ``hold_s`` (default ``safety.hold_s``) later, on
        a control step."""
        hold_s = mission.safety.hold_s if hold_s is None else hold_s
        return whole_step(t_us / 1e6 + hold_s, mission.timing.control_period_us)

    def reference_at(self, t_us: int) -> ReferenceSample | None:
        """The team leader's reference at step ``t_us`` (None for a follower): braking, then descent."""
        if self.braking is None or self.descent is None:
            return None
        t_s = t_us / 1e6
        return self.braking.sample(t_s) if t_s < self.descent.t0_s else self.descent.sample(t_s)
