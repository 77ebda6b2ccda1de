"""`swarm-gcs check` and `swarm-gcs schema`: validate mission files, and print their JSON Schema."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from protocols.errors import UserError


def _check(args: argparse.Namespace) -> int:
    """Validate each mission and plan its obstacles; print ``ok``, its summary and the plan's phases,
    or every problem (a mission the planner cannot solve says "no feasible path: ..."). 1 if any failed.
    """
    from gcs.flight.mission_check import checked_plan
    from protocols.mission import load_mission

    failed = False
    for path in args.missions:
        try:
            mission = load_mission(path)
            plan = checked_plan(mission, str(path), Path(path))
        except UserError as error:
            print(error, file=sys.stderr)
            failed = True
            continue
        print(f"ok {path}")
        print(f"   {mission.summary()}")
        if plan is not None:
            phases = " -> ".join(phase.formation for phase in plan.phases)
            print(
                f"   plan: {phases}; path {plan.cost_m:.1f} m flown in all, min clearance "
                f"{plan.min_clearance_m:.2f} m, min separation {plan.min_separation_m:.2f} m"
            )
    return 1 if failed else 0


def _schema(args: argparse.Namespace) -> int:
    """Print the mission file's JSON Schema, for editors that validate and complete YAML."""
    from protocols.mission import Mission

    schema = Mission.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "swarm-gcs mission"
    print(json.dumps(schema, indent=args.indent, ensure_ascii=False))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``check`` and ``schema`` subcommands."""
    check = subparsers.add_parser(
        "check",
        help="validate mission files",
        description="Validate mission files and plan their obstacles: print 'ok', a summary and "
        "the planned formation phases for each, or every problem (file:line: field: what is wrong; "
        "'no feasible path: ...' when the obstacles cannot be passed) and exit 1.",
    )
    check.add_argument("missions", nargs="+", metavar="MISSION", help="mission file (YAML or JSON)")
    check.set_defaults(func=_check)
    schema = subparsers.add_parser(
        "schema",
        help="print the mission file JSON Schema",
        description="Print the JSON Schema of mission files, e.g. for the YAML language server.",
    )
    schema.add_argument("--indent", type=int, default=2, help="JSON indentation (default 2)")
    schema.set_defaults(func=_schema)
