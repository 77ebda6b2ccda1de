"""By hand: the control law's own sensitivity to delayed neighbour states, with no network.

S1 flown in process (``tests/support/inprocess_flight.fly_in_process``: the SITL's Fleet in 20 ms
lockstep with the GCS's control step, judged from the Fleet's telemetry by ``compute_metrics``)
with every agent's neighbour states some control steps old, extrapolated to the step by their
velocity as a real-time agent's are (``gcs.agents.steps._neighbour_input``), its own state fresh.
Deterministic: a row replays exactly. The multi-host sweep (``benchmarks/netns_sweep.py``) flies
the same delays over a real network in real time; the difference is what the network and the
machine add.

    python benchmarks/delay_in_process.py [--delay-ms 0 20 40 60 100 160 200]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocols.mission import load_mission
from tests.scenarios.conftest import MISSIONS
from tests.support.inprocess_flight import fly_in_process


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--delay-ms", type=int, nargs="*", default=[0, 20, 40, 60, 100, 160, 200])
    args = parser.parse_args()
    mission = load_mission(MISSIONS / "paper-s1-diamond.yaml")
    period_ms = mission.timing.control_period_us // 1000
    print(
        "| neighbour states' age ms | convergence after lift-off s | steady RMS m | steady peak m "
        "| goal error m |"
    )
    print("|---|---|---|---|---|")
    for delay_ms in args.delay_ms:
        if delay_ms % period_ms:
            print(f"delay_in_process: {delay_ms} ms is not a whole number of {period_ms} ms", file=sys.stderr)
            return 2
        metrics = fly_in_process(mission, None, delay_ms // period_ms).metrics
        formation, goal = metrics["formation"], metrics["goal"]
        convergence = formation["convergence_after_liftoff_s"]
        print(
            f"| {delay_ms} | {'never' if convergence is None else f'{convergence:.2f}'} "
            f"| {formation['steady_state_rms_m']:.4f} | {formation['steady_state_peak_m']:.3f} "
            f"| {goal['error_m']:.3f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
