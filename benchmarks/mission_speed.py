"""How fast the mission run flies in lockstep: S1, and grid formations of 16, 64 and 128 vehicles.

Run by hand (it takes minutes and loads both cores):

    python benchmarks/mission_speed.py                 # S1 and grids of 16, 64, 128
    python benchmarks/mission_speed.py --grids 16      # S1 and one grid
    python benchmarks/mission_speed.py --grids 16 64 --agents groups   # agents in CPU-count processes

For each run it prints the wall time of the lockstep flight (start step to touchdown step), its
simulated duration and real-time factor, the wall time of the whole run (with the landing, paced at
real time), and the GCS cost per vehicle per control step: the CPU time of this process (agents as
threads, their zenoh sessions, the supervisor; the simulator is a separate process and not
counted, nor are the agents with ``--agents processes`` or ``groups``) divided by vehicles ×
control steps, over the lockstep flight (from the progress ticks) and over the whole run (which
adds preflight, landing, and the metrics and figures computed from the logs afterwards). Targets
(issue 4): S1 ≥ 20x real time; 64 vehicles at 50 Hz faster than real time on the project's 2-core
machine.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from gcs.agents.runner import AgentsMode
from gcs.run.supervisor import RunResult, Supervisor
from protocols.errors import UserError

S1 = Path(__file__).resolve().parents[1] / "missions" / "paper-s1-diamond.yaml"
GRID_SPACING_M = 2.0
LEG_M = 5.0
ALTITUDE_M = 3.0


def grid_mission(count: int) -> dict:
    """A grid of ``count`` vehicles (leader at a corner) that climbs and flies a straight leg north.

    Vehicles start on their slots, so the run measures the cost of flying a formation, not of
    forming one; the neighbour graph is each vehicle's 4 nearest (a complete graph of 128 vehicles
    would cost 128² state decodes a step and is not what a swarm that size would use).
    """
    columns = math.ceil(math.sqrt(count))
    offsets = {}
    vehicles = []
    for i in range(count):
        row, column = divmod(i, columns)
        offset = [-GRID_SPACING_M * column, -GRID_SPACING_M * row, 0.0]
        name = f"V{i + 1}"
        offsets[name] = offset
        vehicles.append(
            {
                "system_id": i + 1,
                "name": name,
                "role": "leader" if i == 0 else "follower",
                "initial_position_m": offset,
            }
        )
    return {
        "swarm": f"bench-grid-{count}",
        "vehicles": vehicles,
        "formations": {"grid": {"kind": "custom", "offsets_m": offsets}},
        "topology": {"kind": "nearest_k", "k": 4},
        "reference": {
            "goal_m": [0.0, LEG_M, ALTITUDE_M],
            "climb_altitude_m": ALTITUDE_M,
            "climb_speed_mps": 1.0,
            "cruise_speed_mps": 1.0,
            "acceptance_radius_m": 0.5,
        },
        # A loaded 2-core machine can take longer than the default second for one lockstep step of
        # a large swarm; a silent neighbour would still be noticed, by its zenoh presence at once.
        "safety": {"link_loss_timeout_s": 10.0},
        "timing": {"clock": "lockstep", "time_limit_s": 120},
        "outputs": {"plots": False},
    }


@dataclass
class Measured:
    """One flown mission: its result, this process's CPU over the whole run, and progress ticks.

    Attributes:
        result: what the supervisor returned.
        cpu_s: CPU seconds of this process over the whole run (preflight, flight, landing, metrics
            and figures from the logs).
        ticks: ``(simulated s, CPU s)`` at each progress tick of the run (every 0.5 s of wall time).
    """

    result: RunResult
    cpu_s: float
    ticks: list[tuple[float, float]] = field(default_factory=list)

    def flight_cpu_per_step_us(self, vehicles: int, period_us: int) -> float:
        """CPU per vehicle per control step over the lockstep flight (1 s trimmed at both ends).

        The flight starts at the last tick's simulated time minus the run's simulated duration (the
        landing after it is paced in real time, so the last tick is within half a second of the end).
        """
        if not self.ticks or not self.result.lockstep_sim_s:
            return math.nan
        start_s = max(sim for sim, _ in self.ticks) - self.result.sim_s
        end_s = start_s + self.result.lockstep_sim_s
        inside = [(sim, cpu) for sim, cpu in self.ticks if start_s + 1.0 <= sim <= end_s - 1.0]
        if len(inside) < 2 or inside[-1][0] <= inside[0][0]:
            return math.nan
        steps = (inside[-1][0] - inside[0][0]) * 1e6 / period_us
        return (inside[-1][1] - inside[0][1]) / (steps * vehicles) * 1e6


def measure(mission_path: Path, out_dir: Path, agents: str) -> Measured:
    """Fly one mission; the result, this process's CPU seconds during it and the progress ticks."""
    ticks: list[tuple[float, float]] = []
    cpu0 = time.process_time()
    supervisor = Supervisor(
        mission_path,
        out_dir,
        agents=agents,
        on_progress=lambda sim_s: ticks.append((sim_s, time.process_time())),
    )
    result = supervisor.run()
    return Measured(result, time.process_time() - cpu0, ticks)


def report(label: str, measured: Measured, vehicles: int, period_us: int) -> None:
    """Print one line of figures."""
    result = measured.result
    steps = result.sim_s * 1e6 / period_us
    per_step_us = measured.cpu_s / max(steps * vehicles, 1) * 1e6
    flight_us = measured.flight_cpu_per_step_us(vehicles, period_us)
    sim_s, wall_s = result.lockstep_sim_s, result.lockstep_wall_s
    rtf = sim_s / wall_s if wall_s > 0 else float("nan")
    status = "ok" if result.ok else "FAILED: " + "; ".join(result.reasons)
    print(
        f"{label:<8} vehicles {vehicles:4d}  lockstep flight {sim_s:5.1f} s simulated in {wall_s:6.2f} s "
        f"= {rtf:6.2f}x real time  (whole run incl. landing {result.wall_s:5.1f} s)  "
        f"GCS CPU {flight_us:5.0f} us/vehicle/step in flight ({per_step_us:5.0f} whole run)  {status}",
        flush=True,
    )


def main() -> None:
    """Run the benchmark (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grids", type=int, nargs="*", default=[16, 64, 128], help="grid sizes to fly")
    parser.add_argument("--skip-s1", action="store_true", help="fly only the grids")
    parser.add_argument(
        "--agents",
        default="threads",
        metavar="threads|processes|groups[:K]",
        help="agents as threads here, one process each, or K processes of threads (default K: the "
        "CPU count); with processes or groups the GCS CPU counts the supervisor only",
    )
    args = parser.parse_args()
    try:
        AgentsMode.parse(args.agents)  # a bad value fails in one line before anything flies
    except UserError as error:
        raise SystemExit(f"mission_speed.py: error: {error}") from None
    with tempfile.TemporaryDirectory(prefix="mission-speed-") as tmp:
        root = Path(tmp)
        if not args.skip_s1:
            report("S1", measure(S1, root / "s1", args.agents), 4, 20000)
        for count in args.grids:
            path = root / f"grid-{count}.yaml"
            path.write_text(yaml.safe_dump(grid_mission(count)))
            report(f"grid {count}", measure(path, root / f"grid-{count}", args.agents), count, 20000)


if __name__ == "__main__":
    main()
