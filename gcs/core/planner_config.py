"""The planner's configuration: what it needs from a mission, as plain numbers, and its checks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocols.errors import UserError


@dataclass(frozen=True)
class PlannerConfig:
    """What the planner needs from the mission (ENU metres, seconds, m/s).

    Attributes:
        sysids: the vehicles, in the order of ``nominal_offsets_m``.
        leader: sysid of the swarm leader.
        start_enu_m: where the leader's horizontal path starts (its position after the climb).
        goal_enu_m: the leader's goal.
        via_enu_m: waypoints the leader's path passes through, in order, before the goal.
        altitude_m: altitude (ENU z) where the path begins (after the climb).
        stop_altitudes_m: the altitudes of the start, each of ``via_enu_m`` and the goal, in order;
            the path climbs or descends linearly in horizontal arc length between them. Empty:
            ``altitude_m`` everywhere.
        nominal_offsets_m: per vehicle, its offset from the leader in the nominal formation
            (the leader's own is (0, 0)); ENU, or the path frame when ``rotate_with_heading``.
        spacing_m: the mission's separation: distance between neighbours in a file, and between
            the two files of a split.
        min_separation_m: least vehicle–vehicle distance allowed at any time, transitions included.
        safety_margin_m: least distance between a vehicle's body and an obstacle.
        vehicle_radius_m: vehicle radius (clearance from an obstacle centre line is margin + radius).
        detection_range_m: the leader "sees" an obstacle within this distance, and switches then.
        look_ahead_m: the nominal formation is restored only when it is clear this far ahead.
        cruise_speed_mps: speed along the paths.
        transition_time_s: time a formation change takes (the paper: 5 s to the line).
        rotate_with_heading: nominal offsets rotate with the leader's heading (path frame).
        nominal_name: name of the nominal formation (e.g. "diamond").
        nominal_edges: consensus edges of the nominal formation (sysid pairs); None gives every
            follower an edge to the leader.
        cost: what chooses between feasible topologies: "path_length" (total distance flown by
            all vehicles) or "energy" (Σ ∫‖v‖² dt, the kinetic effort of the relative motion).
        split_margin: a split into teams is taken only when it costs at least this fraction less
            than the best single-team candidate: teams do not share states, so a split must pay
            for the robustness it gives up.
        turn_radius_m: corner rounding radius wanted on the paths.
        path_tolerance_m: how far a path may stray outside the inflated obstacles (polygonal
            approximation of circles).
        sample_step_m: arc-length step of the safety check.
        tracking_allowance_m: how far a vehicle may fly off its planned path, metres: every path
            and rollout keeps the clearance plus this (see ``planner_mission.TRACKING_ALLOWANCE_M``).
        separation_allowance_m: how much nearer than planned two vehicles may fly while their
            relative position changes (transitions, files at corners, splits and merges), metres:
            such pairs keep the minimum separation plus this (see
            ``planner_mission.SEPARATION_ALLOWANCE_M``); rigid pairs keep the minimum separation.
    """

    sysids: tuple[int, ...]
    leader: int
    start_enu_m: tuple[float, float]
    goal_enu_m: tuple[float, float]
    altitude_m: float
    nominal_offsets_m: tuple[tuple[float, float], ...]
    spacing_m: float
    min_separation_m: float
    safety_margin_m: float
    vehicle_radius_m: float
    detection_range_m: float
    look_ahead_m: float
    cruise_speed_mps: float
    transition_time_s: float = 5.0
    rotate_with_heading: bool = False
    nominal_name: str = "nominal"
    nominal_edges: tuple[tuple[int, int], ...] | None = None
    via_enu_m: tuple[tuple[float, float], ...] = ()
    stop_altitudes_m: tuple[float, ...] = ()
    cost: str = "path_length"
    split_margin: float = 0.05
    turn_radius_m: float = 5.0
    path_tolerance_m: float = 0.25
    tracking_allowance_m: float = 0.0
    separation_allowance_m: float = 0.0
    sample_step_m: float = 0.25

    @property
    def clearance_m(self) -> float:
        """Least distance from a vehicle's planned centre to an obstacle surface, metres: the margin
        and the vehicle's radius, and the allowance for where it flies off its plan."""
        return self.safety_margin_m + self.vehicle_radius_m + self.tracking_allowance_m

    @property
    def moving_separation_m(self) -> float:
        """Least planned distance of two vehicles whose relative position changes, metres."""
        return self.min_separation_m + self.separation_allowance_m

    @property
    def stop_clearance_m(self) -> float:
        """Least clearance of the leader's start, waypoints and goal, metres: it rests there, so no
        tracking allowance (the mission's checks hold them to the margin)."""
        return self.safety_margin_m + self.vehicle_radius_m

    @property
    def transition_m(self) -> float:
        """Leader travel during one formation change, metres."""
        return self.transition_time_s * self.cruise_speed_mps


def validate_config(config: PlannerConfig) -> None:
    if config.leader not in config.sysids:
        raise UserError(f"planner: leader {config.leader} is not one of the vehicles {list(config.sysids)}.")
    if len(config.nominal_offsets_m) != len(config.sysids):
        raise UserError(
            f"planner: nominal_offsets_m has {len(config.nominal_offsets_m)} entries for "
            f"{len(config.sysids)} vehicles; give one offset per vehicle."
        )
    leader_offset = config.nominal_offsets_m[config.sysids.index(config.leader)]
    if np.linalg.norm(leader_offset) > 1e-9:
        raise UserError(f"planner: the leader's nominal offset must be (0, 0), not {leader_offset}.")
    if config.stop_altitudes_m and len(config.stop_altitudes_m) != len(config.via_enu_m) + 2:
        raise UserError(
            f"planner: stop_altitudes_m has {len(config.stop_altitudes_m)} entries for "
            f"{len(config.via_enu_m) + 2} stops (start, waypoints, goal); give one altitude per stop."
        )
    if not 0.0 <= config.split_margin < 1.0:
        raise UserError(f"planner: split_margin must be in [0, 1), got {config.split_margin}.")
    if config.cost not in ("path_length", "energy"):
        raise UserError(f"planner: cost must be 'path_length' or 'energy', not {config.cost!r}.")
    if config.tracking_allowance_m < 0.0 or config.separation_allowance_m < 0.0:
        raise UserError("planner: the tracking and separation allowances must not be negative.")
    for name in ("spacing_m", "cruise_speed_mps", "transition_time_s", "sample_step_m", "path_tolerance_m"):
        if getattr(config, name) <= 0.0:
            raise UserError(f"planner: {name} must be positive, got {getattr(config, name)}.")
    if config.spacing_m < config.min_separation_m:
        raise UserError(
            f"planner: spacing_m ({config.spacing_m} m) is below min_separation_m "
            f"({config.min_separation_m} m); a single file could not keep the separation."
        )
