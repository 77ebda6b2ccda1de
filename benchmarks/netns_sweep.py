"""By hand (root): formation error of scenario 1 flown across hosts, against network loss and delay.

Each row is one real-time flight of the paper's S1 (``speed_up`` 1) with vehicles 1-2 on one host
and 3-4 on another (network namespaces, ``tests/integration/netns``), the zenoh channel over
mutual TLS, and the given faults on everything each host sends. The figures come from the run's
``metrics.json`` (the logged telemetry). Delay rows need netem; on a kernel without it they are
listed as not measured, with the reason.

    python benchmarks/netns_sweep.py [--loss 0 1 5 10 20] [--delay 0 10 50 100] [--jitter-pct 20]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.integration.netns.lab import Lab, Shape, netem_missing, unavailable
from tests.integration.netns.swarm import fly, secured_mission
from tests.scenarios.conftest import MISSIONS

GROUPS = [(1, 2), (3, 4)]


def row(lab: Lab, directory: Path, shape: Shape) -> str:
    """One flight under ``shape``: a markdown table row."""
    lab.shape(shape)
    run_dir = directory / f"d{shape.delay_ms:g}-l{shape.loss_pct:g}"
    run_dir.mkdir()
    mission = secured_mission(MISSIONS / "paper-s1-diamond.yaml", run_dir, lab, GROUPS)
    started = time.monotonic()
    try:
        result = fly(mission, run_dir / "out", lab, GROUPS)
    except Exception as error:  # a row of the table, not the end of the sweep
        faults = f"{shape.delay_ms:g} ± {shape.jitter_ms:g} | {shape.loss_pct:g}"
        return f"| {faults} | raised {type(error).__name__}: {error} | | | | | |"
    wall_s = time.monotonic() - started
    formation = result.metrics.get("formation", {})
    goal = result.metrics.get("goal", {})
    losses = sum(reason.startswith("vehicle loss:") for reason in result.reasons)
    collisions = result.metrics.get("collisions", {}).get("count", "?")
    verdict = "ok" if result.ok else f"failed: {losses} loss epochs, {collisions} collision reports"
    return (
        f"| {shape.delay_ms:g} ± {shape.jitter_ms:g} | {shape.loss_pct:g} | {verdict} "
        f"| {formation.get('convergence_after_liftoff_s', float('nan')):.2f} "
        f"| {formation.get('steady_state_rms_m', float('nan')):.4f} "
        f"| {formation.get('steady_state_peak_m', float('nan')):.3f} "
        f"| {goal.get('error_m', float('nan')):.3f} | {wall_s:.0f} |"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loss", type=float, nargs="*", default=[0.0, 1.0, 5.0, 10.0, 15.0, 20.0])
    parser.add_argument("--delay", type=float, nargs="*", default=[10.0, 50.0, 100.0])
    parser.add_argument("--jitter-pct", type=float, default=20.0, help="jitter as a share of the delay")
    args = parser.parse_args()
    reason = unavailable()
    if reason:
        print(f"netns_sweep: {reason}", file=sys.stderr)
        return 2
    no_netem = netem_missing()
    print(
        "| delay ms (one way) | loss % | verdict | convergence after lift-off s | steady RMS m "
        "| steady peak m | goal error m | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="netns-sweep-") as scratch, Lab(2, "sgs") as lab:
        for loss in args.loss:
            print(row(lab, Path(scratch), Shape(loss_pct=loss)), flush=True)
        for delay in args.delay:
            shape = Shape(delay, delay * args.jitter_pct / 100.0)
            if no_netem:
                print(
                    f"| {delay:g} ± {shape.jitter_ms:g} | 0 | not measured: {no_netem} | | | | | |",
                    flush=True,
                )
            else:
                print(row(lab, Path(scratch), shape), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
