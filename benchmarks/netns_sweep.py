"""By hand (root): formation error of scenario 1 flown across hosts, against network loss and delay.

Each row is one real-time flight of the paper's S1 (``speed_up`` 1) with vehicles 1-2 on one host
and 3-4 on another (network namespaces, ``tests/integration/netns``), the zenoh channel over
mutual TLS, and the given faults on everything each host sends: loss by nftables, delay and jitter
by the lab's user-space delay link (``delay_link.py``: delay ± a uniform jitter, in order; this
kernel has no netem; the loss rows fly a lab of kernel links). The figures come from the run's
``metrics.json`` (the logged telemetry);
"false losses" counts the vehicles the swarm took for lost (none was silenced, so every one is
false); "oldest state" is the oldest any vehicle's newest state was, in flight, as the
supervisor's session on the lab network held it (``StateAges``); "probe" is what the link did to
200 UDP datagrams from host 1 to host 2 (one every 5 ms) just before the flight: one-way
minimum / median / maximum in ms, and how many came; "link drops" counts the frames the kernel
dropped on the hosts' links during the row (none asked for); "load" is the machine's 1-minute
load average as the flight began and ended (real time on a shared machine: see docs/RESILIENCE.md).

    sudo python benchmarks/netns_sweep.py [--loss 0 1 5 10 15 20] [--delay 10 25 50 100] \\
        [--jitter-pct 0 25] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.integration.netns.lab import Lab, Shape, unavailable
from tests.integration.netns.swarm import StateAges, fly, secured_mission
from tests.scenarios.conftest import MISSIONS

GROUPS = [(1, 2), (3, 4)]
PROBES = 200
HEADER = (
    "| delay ms (one way) | loss % | probe ms (min / median / max, received) | verdict | false losses "
    "| convergence after lift-off s | steady RMS m | steady peak m | goal error m | oldest state s "
    "| link drops | load | wall s |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def _figure(value: object, digits: int) -> str:
    return f"{value:.{digits}f}" if isinstance(value, int | float) else "–"


def _probe(lab: Lab) -> str:
    one_way_ms = sorted(one_way * 1e3 for _, one_way in lab.one_way_s(1, 2, PROBES, 0.005))
    if not one_way_ms:
        return f"none of {PROBES} came"
    median = one_way_ms[len(one_way_ms) // 2]
    return f"{one_way_ms[0]:.1f} / {median:.1f} / {one_way_ms[-1]:.1f}, {len(one_way_ms)}"


def row(lab: Lab, directory: Path, shape: Shape) -> str:
    """One flight under ``shape``: a markdown table row."""
    lab.shape(shape)
    faults = f"{shape.delay_ms:g} ± {shape.jitter_ms:g} | {shape.loss_pct:g} | {_probe(lab)}"
    run_dir = directory / f"d{shape.delay_ms:g}-j{shape.jitter_ms:g}-l{shape.loss_pct:g}"
    run_dir.mkdir()
    mission = secured_mission(MISSIONS / "paper-s1-diamond.yaml", run_dir, lab, GROUPS)
    ages = StateAges()
    drops_before = lab.link_drops()
    load_before = os.getloadavg()[0]
    started = time.monotonic()
    try:
        result = fly(mission, run_dir / "out", lab, GROUPS, ages)
    except Exception as error:  # a row of the table, not the end of the sweep
        return f"| {faults} | raised {type(error).__name__}: {error} | | | | | | | | | | |"
    wall_s = time.monotonic() - started
    ages.write_csv(run_dir / "state-ages.csv")
    metrics = result.metrics
    formation, goal = metrics.get("formation") or {}, metrics.get("goal") or {}
    losses = sum(reason.startswith("vehicle loss:") for reason in result.reasons)
    collisions = (metrics.get("collisions") or {}).get("count", "?")
    verdict = "ok" if result.ok else f"failed ({collisions} collisions): " + "; ".join(result.reasons)[:160]
    liftoff, end = metrics.get("liftoff_s"), metrics.get("flight_end_s")
    worst = ages.worst_s(liftoff, end) if liftoff is not None and end is not None else {}
    return (
        f"| {faults} | {verdict} | {losses} "
        f"| {_figure(formation.get('convergence_after_liftoff_s'), 2)} "
        f"| {_figure(formation.get('steady_state_rms_m'), 4)} "
        f"| {_figure(formation.get('steady_state_peak_m'), 3)} "
        f"| {_figure(goal.get('error_m'), 3)} | {_figure(max(worst.values(), default=None), 3)} "
        f"| {lab.link_drops() - drops_before} | {load_before:.0f}–{os.getloadavg()[0]:.0f} | {wall_s:.0f} |"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loss", type=float, nargs="*", default=[0.0, 1.0, 5.0, 10.0, 15.0, 20.0])
    parser.add_argument("--delay", type=float, nargs="*", default=[10.0, 25.0, 50.0, 100.0])
    parser.add_argument(
        "--jitter-pct", type=float, nargs="*", default=[0.0, 25.0], help="jitters, as shares of the delay"
    )
    parser.add_argument("--out", type=Path, help="keep the runs here (default: a scratch directory)")
    args = parser.parse_args()
    reason = unavailable()
    if reason:
        print(f"netns_sweep: {reason}", file=sys.stderr)
        return 2
    print(HEADER, flush=True)
    with tempfile.TemporaryDirectory(prefix="netns-sweep-") as scratch:
        directory = args.out or Path(scratch)
        directory.mkdir(parents=True, exist_ok=True)
        if args.loss:
            with Lab(2, "sgs") as lab:  # kernel links: the loss rows owe nothing to the delay link
                for loss in args.loss:
                    print(row(lab, directory, Shape(loss_pct=loss)), flush=True)
        if args.delay:
            with Lab(2, "sgs", delayed=True) as lab:
                for delay in args.delay:
                    for jitter_pct in args.jitter_pct:
                        print(row(lab, directory, Shape(delay, delay * jitter_pct / 100.0)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
