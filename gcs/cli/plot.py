"""``swarm-gcs plot DIR``: recompute a run's metrics.json and redraw its figures from its logs."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plot`` subcommand."""
    parser = subparsers.add_parser(
        "plot",
        help="redraw a run's figures and metrics.json from its telemetry logs",
        description=(
            "Read the vehicle-<sysid>.tlog files, epochs.jsonl and mission.yaml of a run directory "
            "(as `swarm-gcs run --out DIR` leaves them), write DIR/metrics.json and the PNG figures."
        ),
    )
    parser.add_argument("directory", type=Path, metavar="DIR", help="the run directory")
    parser.add_argument("--no-figures", action="store_true", help="write metrics.json only")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Process the run directory and list what was written."""
    from gcs.results.process import process_run

    for path in process_run(args.directory, figures=not args.no_figures):
        print(path)
    return 0
