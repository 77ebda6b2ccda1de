"""What a vehicle notices of the obstacles its map does not have, and whether one blocks the flight.

The planner flies the mission's map (``obstacles``). An unmapped obstacle (``unmapped_obstacles``)
is in the world but unknown before take-off; a vehicle detects it once it is within
``planner.detection_range_m`` of the vehicle's measured position (its own telemetry), the range
the paper's leader "sees" obstacles from. The built-in SITL has no range sensor on the wire yet,
so the detection is simulated here from the mission's world, against the position the vehicle
reports. Every vehicle watches, not only the leader: a follower passing closer sees it first.

A detected obstacle blocks the flight when the rest of the planned flight (every vehicle's slot,
from this step to the landing, as every agent computes it from the mission) passes within the
obstacle margin of it. The agent then holds (``gcs.agents.agent``); one that does not block is only
noted.

The index of a sighting is the obstacle's index in the program's mission: after a re-plan the
obstacles seen so far are on its map and no longer in its ``unmapped_obstacles``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.flight.program import FlightProgram
from protocols.geometry import obstacle_clearance
from protocols.world import Obstacle

_LEADER_SAMPLE_STEPS = 5  # leader reference sampled every 5 control steps (0.1 s at 50 Hz)


@dataclass(frozen=True)
class Sighting:
    """An unmapped obstacle as one vehicle first detected it.

    Attributes:
        index: the obstacle's index in the mission's ``unmapped_obstacles``.
        obstacle: the obstacle.
        t_us: the step it was detected at.
        distance_m: the vehicle's clearance to it then (centre to surface).
        planned_clearance_m: the closest the rest of the planned flight comes to it.
        blocks: the planned flight passes within the obstacle margin of it.
    """

    index: int
    obstacle: Obstacle
    t_us: int
    distance_m: float
    planned_clearance_m: float
    blocks: bool

    def describe(self, margin_m: float) -> str:
        """One sentence for the run's report."""
        where = _where(self.obstacle)
        if self.planned_clearance_m < 0.0:
            verdict = "the planned flight goes through it"
        elif self.blocks:
            verdict = (
                f"the planned flight passes {self.planned_clearance_m:.2f} m from it (margin {margin_m:g} m)"
            )
        else:
            verdict = f"the planned flight keeps {self.planned_clearance_m:.2f} m from it"
        return (
            f"unmapped obstacle {self.index} ({where}) detected {self.distance_m:.1f} m away at "
            f"t={self.t_us / 1e6:.2f} s; {verdict}"
        )


class ObstacleWatch:
    """One vehicle's watch for unmapped obstacles (module docstring).

    Args:
        program: what the swarm flies (its mission's unmapped obstacles are watched for).
    """

    def __init__(self, program: FlightProgram) -> None:
        mission = program.mission
        self.unmapped = tuple(mission.unmapped_obstacles)
        self.range_m = mission.planner.detection_range_m
        self.margin_m = mission.safety.obstacle_margin_m
        self.period_us = mission.timing.control_period_us
        self.flight = program.flight
        self.schedule = program.schedule
        self._seen: set[int] = set()

    def look(
        self, pos_enu_m: np.ndarray, t_us: int, offsets_m: dict[int, tuple[float, float, float]]
    ) -> Sighting | None:
        """The first unmapped obstacle detected at this step that had not been seen before, or None.

        Args:
            pos_enu_m: the vehicle's measured position.
            t_us: the step.
            offsets_m: every vehicle's offset from its team leader in force now (ENU), for the
                planned slots when the mission has no obstacle plan.
        """
        for index, obstacle in enumerate(self.unmapped):
            if index in self._seen:
                continue
            distance = float(
                obstacle_clearance(np.asarray(pos_enu_m, dtype=float)[None, :], [obstacle])[0, 0]
            )
            if distance <= self.range_m:
                self._seen.add(index)
                planned = float(obstacle_clearance(self._planned_points(t_us, offsets_m), [obstacle]).min())
                return Sighting(index, obstacle, t_us, distance, planned, planned < self.margin_m)
        return None

    def _planned_points(self, t_us: int, offsets_m: dict[int, tuple[float, float, float]]) -> np.ndarray:
        """Every vehicle's planned position from step ``t_us`` to the landing, (M, 3) ENU metres."""
        if self.schedule is not None:
            k = (t_us - self.flight.start_t_us) // self.period_us
            slots = self.schedule.planned_m[max(k, 0) :]
            heights = self.schedule.altitude_m[max(k, 0) :]
            altitude = np.broadcast_to(heights[:, None, None], (*slots.shape[:2], 1))
            return np.concatenate([slots, altitude], axis=2).reshape(-1, 3)
        steps = range(t_us, max(self.flight.land_t_us, t_us) + 1, _LEADER_SAMPLE_STEPS * self.period_us)
        leader = np.array([self.flight.reference_at(step).pos_enu_m for step in steps])
        offsets = np.array(list(offsets_m.values()), dtype=float)
        return (leader[:, None, :] + offsets[None, :, :]).reshape(-1, 3)


def _where(obstacle: Obstacle) -> str:
    """A short description of an obstacle's place and size."""
    if obstacle.kind == "circle":
        x, y = obstacle.center_m
        return f"circle at ({x:g}, {y:g}) m, radius {obstacle.radius_m:g} m"
    if obstacle.kind == "segment":
        return f"wall from {tuple(obstacle.start_m)} to {tuple(obstacle.end_m)} m"
    return f"polygon of {len(obstacle.vertices_m)} vertices"
