"""Planning time for random fields of 10, 100 and 1,000 obstacles (run by hand).

Two figures per field size: the leader's path alone (visibility graph + A* + corner rounding:
the part that re-planning in flight repeats) and the whole plan of a 4-vehicle diamond (path,
topology switching, rollout checks). Fields are seeded, so runs are comparable: circles of
radius 1-5 m and walls 2-10 m long, uniformly placed in a 500 m x 500 m square, keeping the start
(0, 250) and the goal (500, 250) clear. Target: under 50 ms for 100 obstacles. Times are
process CPU times (the machine is shared, so wall times vary with the load).

    python benchmarks/planner.py [--repeats 5] [--seed 1] [--sizes 10 100 1000] [--wall]

``--wall`` adds the whole plan of a 1,100 m wall across a 35 m route (see ``WALL_CONFIG``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from gcs.core.obstacle_field import ObstacleField
from gcs.core.planner import PlannerConfig, plan_mission
from gcs.core.visibility import shortest_path, smooth_corners
from protocols.world import Segment

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository root, for tests.support
from tests.support.obstacle_fields import KeepClear, random_obstacles

START = (0.0, 250.0)
GOAL = (500.0, 250.0)
CONFIG = PlannerConfig(
    sysids=(1, 2, 3, 4),
    leader=1,
    start_enu_m=START,
    goal_enu_m=GOAL,
    altitude_m=5.0,
    nominal_offsets_m=((0.0, 0.0), (-5.0, 5.0), (-10.0, 0.0), (-5.0, -5.0)),
    spacing_m=5.0,
    min_separation_m=2.0,
    safety_margin_m=1.0,
    vehicle_radius_m=0.0,
    detection_range_m=20.0,
    look_ahead_m=10.0,
    cruise_speed_mps=2.0,
    nominal_name="diamond",
)


def random_field(count: int, rng: np.random.Generator) -> list:
    """``count`` circles (70 %) and walls (30 %), none within 15 m of the start or the goal."""
    return random_obstacles(
        rng,
        count,
        x_m=(0.0, 500.0),
        y_m=(0.0, 500.0),
        circle_share=0.7,
        radius_m=(1.0, 5.0),
        half_length_m=(1.0, 5.0),
        thickness_m=0.2,
        keep_clear=[KeepClear([START, GOAL], 15.0)],
    )


def leader_path_s(obstacles: list) -> float:
    """CPU time of the leader's path alone, seconds."""
    began = time.process_time()
    field = ObstacleField.from_obstacles(obstacles)
    raw = shortest_path(START, GOAL, field, CONFIG.clearance_m, CONFIG.path_tolerance_m)
    if raw is not None:
        smooth_corners(raw, field, CONFIG.clearance_m, CONFIG.turn_radius_m)
    return time.process_time() - began


def whole_plan_s(obstacles: list) -> tuple[float, str]:
    """CPU time of the whole plan, seconds, and a short description of its outcome."""
    began = time.process_time()
    result = plan_mission(CONFIG, obstacles)
    elapsed = time.process_time() - began
    if not result.feasible:
        return elapsed, result.problem[:60]
    kinds = sorted({p.formation.split(" stage")[0] for p in result.plan.phases})
    return elapsed, f"{len(result.plan.phases)} phases ({', '.join(kinds)})"


# The field that once took minutes: a 1,100 m wall across a 35 m route (the generality
# scenario's 4-vehicle diamond at 1 m/s), so that every path and rollout is a kilometre long.
WALL_CONFIG = replace(
    CONFIG,
    start_enu_m=(50.0, 75.0),
    goal_enu_m=(50.0, 40.0),
    nominal_offsets_m=((0.0, 0.0), (6.0, 6.0), (-6.0, 6.0), (0.0, 12.0)),
    spacing_m=6.0,
    detection_range_m=15.0,
    cruise_speed_mps=1.0,
)
LONG_WALL = [Segment(start_m=(-500.0, 57.0), end_m=(600.0, 57.0), thickness_m=0.2)]


def main() -> None:
    """Print median timings per field size (and the long wall's with ``--wall``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000])
    parser.add_argument("--wall", action="store_true", help="also plan the 1,100 m wall (seconds)")
    args = parser.parse_args()
    print(f"{'obstacles':>9} {'leader path ms':>15} {'whole plan ms':>14}  outcome")
    for size in args.sizes:
        fields = [random_field(size, np.random.default_rng(args.seed + k)) for k in range(args.repeats)]
        path_ms = [1e3 * leader_path_s(f) for f in fields]
        plans = [whole_plan_s(f) for f in fields]
        plan_ms = [1e3 * elapsed for elapsed, _ in plans]
        print(
            f"{size:>9} {statistics.median(path_ms):>15.1f} {statistics.median(plan_ms):>14.1f}  "
            f"{plans[0][1]} (max {max(path_ms):.0f} / {max(plan_ms):.0f} ms)"
        )
    if args.wall:
        began = time.process_time()
        result = plan_mission(WALL_CONFIG, LONG_WALL)
        outcome = f"{len(result.plan.phases)} phases" if result.feasible else result.problem[:60]
        print(f"{'wall':>9} {'':>15} {1e3 * (time.process_time() - began):>14.1f}  {outcome}")


if __name__ == "__main__":
    main()
