"""``swarm-gcs run MISSION`` (fly a mission, judge it from the logs) and ``swarm-gcs agent`` (one
vehicle's agent as its own process, as the run starts it with ``--agents processes``)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any

from protocols.mavlink_profile import index_for_system_id, tcp_port


def register(subparsers: Any) -> None:
    """Add the ``run`` and ``agent`` subcommands to the ``swarm-gcs`` parser."""
    run = subparsers.add_parser(
        "run",
        help="fly a mission and write its logs, metrics and figures",
        description="Fly a mission: start the simulator (or connect to the vehicles), fly the "
        "formation, land, and judge the run from the logged telemetry. Exit status 1 when the "
        "mission fails (the reason is printed), 2 for a bad mission file.",
    )
    run.add_argument("mission", type=Path, help="mission file (YAML or JSON)")
    run.add_argument("--out", type=Path, help="run directory (default: the mission's outputs.directory)")
    run.add_argument(
        "--agents",
        choices=["threads", "processes"],
        default="threads",
        help="run the per-vehicle agents in this process (default) or as one process each",
    )
    run.set_defaults(func=run_command)

    agent = subparsers.add_parser(
        "agent",
        help="run one vehicle's agent (its link and neighbour channel)",
        description="Run the agent of one vehicle of a mission; prints its outcome as one JSON line.",
    )
    agent.add_argument("mission", type=Path, help="mission file (YAML or JSON)")
    agent.add_argument("--vehicle", type=int, required=True, metavar="SYSID", help="the vehicle's system id")
    agent.add_argument(
        "--connection",
        help="pymavlink connection string (default: the mission's; for sitl vehicles the "
        "conventional TCP port 5760 + 10·i)",
    )
    agent.add_argument("--out", type=Path, help="directory for the vehicle's tlog")
    agent.add_argument(
        "--zenoh-connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to (repeatable; default: the mission's)",
    )
    agent.set_defaults(func=agent_command)


def run_command(args: argparse.Namespace) -> int:
    """Fly the mission; 0 on success, 1 with the reasons on failure."""
    from gcs.supervisor import Supervisor, print_progress

    supervisor = Supervisor(
        args.mission,
        args.out,
        agents=args.agents,
        progress=print_progress if sys.stderr.isatty() else None,
    )
    result = supervisor.run()
    formation = result.metrics.get("formation") or {}
    print(
        f"{'ok' if result.ok else 'FAILED'}: {args.mission} in {result.out_dir} "
        f"({result.sim_s:.1f} s simulated in {result.wall_s:.1f} s, "
        f"convergence {formation.get('convergence_after_liftoff_s')} s after lift-off, "
        f"steady-state RMS {formation.get('steady_state_rms_m')} m)"
    )
    for reason in result.reasons:
        print(f"swarm-gcs run: {reason}", file=sys.stderr)
    return 0 if result.ok else 1


def agent_command(args: argparse.Namespace) -> int:
    """Run one agent until its vehicle has landed; SIGINT/SIGTERM make it land and stop."""
    from gcs.agent import Agent, AgentSettings
    from gcs.neighbours import ChannelConfig
    from protocols.mission import load_mission
    from protocols.mission_models import SITL

    mission = load_mission(args.mission)
    vehicle = mission.vehicle(args.vehicle)
    connection = args.connection or vehicle.connection
    if connection == SITL:
        connection = f"tcp:127.0.0.1:{tcp_port(index_for_system_id(args.vehicle))}"
    channel = ChannelConfig(
        mode=mission.zenoh.mode,
        listen=list(mission.zenoh.listen) if not args.zenoh_connect else [],
        connect=args.zenoh_connect or list(mission.zenoh.connect),
        presence_timeout_s=mission.zenoh.presence_timeout_s,
    )
    stop = threading.Event()

    def request_stop(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    outcome = Agent(mission, args.vehicle, AgentSettings(connection, channel, args.out), stop=stop).run()
    print(json.dumps(dataclasses.asdict(outcome)), flush=True)
    return 0 if outcome.status == "landed" else 1
