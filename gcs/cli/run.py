"""``swarm-gcs run MISSION`` (fly a mission, judge it from the logs) and ``swarm-gcs agent`` (the
agents of one or more vehicles as threads of their own process, as the run starts them with
``--agents processes`` or ``--agents groups[:K]``, or as someone starts them elsewhere for a run
with ``--agents external``; see :mod:`gcs.agents.runner`)."""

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

from protocols.errors import UserError
from protocols.mavlink_profile import index_for_system_id, tcp_port

_REPORT_POLL_S = 0.05  # how often the agent process looks for ended agents to report (s)


def register(subparsers: Any) -> None:
    """Add the ``run`` and ``agent`` subcommands to the ``swarm-gcs`` parser."""
    run = subparsers.add_parser(
        "run",
        help="fly a mission and write its logs, metrics and figures",
        description="Fly a mission: start the simulator (or connect to the vehicles), fly the "
        "formation, land, and judge the run from the logged telemetry. Exit status 1 when the "
        "mission fails (the reason is printed), 2 for a bad mission file or run directory, 3 when "
        "the run's results could not all be written (full disk, read-only directory).",
    )
    run.add_argument("mission", type=Path, help="mission file (YAML or JSON)")
    run.add_argument(
        "--out",
        type=Path,
        help="run directory, new or empty: one that holds a run is refused (default: the mission's "
        "outputs.directory)",
    )
    run.add_argument(
        "--agents",
        default="threads",
        metavar="threads|processes|groups[:K]|external",
        help="run the per-vehicle agents as threads of this process (default), as one process "
        "each, or in K processes of contiguous system ids (default K: the CPU count); external: "
        "start none and wait for 'swarm-gcs agent' processes started elsewhere to join the "
        "mission's zenoh endpoint (docker/README.md)",
    )
    run.add_argument(
        "--mavlink-out",
        action="append",
        default=[],
        metavar="URL",
        help="forward every vehicle's telemetry to this pymavlink output, e.g. udpout:127.0.0.1:14550 "
        "for QGroundControl (repeatable; needs --agents threads)",
    )
    run.add_argument(
        "--mavlink-commands",
        action="store_true",
        help="pass what the forwarded tools send a vehicle on to it (default: refused, read-only)",
    )
    run.set_defaults(func=run_command)

    agent = subparsers.add_parser(
        "agent",
        help="run vehicles' agents (their links and neighbour channels)",
        description="Run the agents of one or more vehicles of a mission, as threads of this "
        "process on one zenoh session; prints each vehicle's outcome as one JSON line when its "
        "agent ends, and publishes it on the zenoh channel for a supervisor that runs with "
        "--agents external (which may also ask it to land). Exit status 0 when all landed, 1 when "
        "one did not, 2 when one failed preflight.",
    )
    agent.add_argument("mission", type=Path, help="mission file (YAML or JSON)")
    agent.add_argument(
        "--vehicle",
        type=int,
        action="append",
        required=True,
        metavar="SYSID",
        help="a vehicle's system id (repeatable)",
    )
    agent.add_argument(
        "--connection",
        action="append",
        default=[],
        help="pymavlink connection string, once per --vehicle in the same order (default: the "
        "mission's; for sitl vehicles the conventional TCP port 5760 + 10·i)",
    )
    agent.add_argument(
        "--out",
        type=Path,
        help="directory for the vehicles' tlogs (for --agents external: the run directory, or a "
        "directory the supervisor sees at the same path, from which it moves them into the run's)",
    )
    agent.add_argument(
        "--zenoh-connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to (repeatable; default: the mission's)",
    )
    agent.add_argument(
        "--preflight-timeout",
        type=float,
        metavar="S",
        help="wall-clock wait for the first heartbeat and for the start epoch (s; default: the agent's own)",
    )
    agent.set_defaults(func=agent_command)


def run_command(args: argparse.Namespace) -> int:
    """Fly the mission; 0 on success, 1 with the reasons on failure, 3 when a result file could not
    be written (:data:`gcs.results.files.RESULTS_INCOMPLETE_STATUS`)."""
    from gcs.results.files import RESULTS_INCOMPLETE_STATUS
    from gcs.run.forwarding import Forwarder
    from gcs.run.supervisor import Supervisor, print_progress

    with Forwarder(args.mavlink_out, allow_commands=args.mavlink_commands) as forwarder:
        supervisor = Supervisor(
            args.mission,
            args.out,
            agents=args.agents,
            progress=print_progress if sys.stderr.isatty() else None,
            taps=(forwarder,) if args.mavlink_out else (),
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
    if result.incomplete:
        print(
            f"swarm-gcs run: the results in {result.out_dir} are incomplete (a file could not be "
            "written); the tlogs written so far are kept",
            file=sys.stderr,
        )
        return RESULTS_INCOMPLETE_STATUS
    return 0 if result.ok else 1


def agent_command(args: argparse.Namespace) -> int:
    """Run the agents until their vehicles have landed; SIGINT/SIGTERM make them land and stop.

    Each vehicle's line is printed as soon as its agent ends (the supervisor reads them as they
    come): its outcome, or ``{"sysid": S, "error": "..."}`` when it failed preflight (also written
    to stderr). The same is published as the vehicle's :class:`protocols.codec.AgentReport` (with
    where its tlog is) for a supervisor that did not start this process, whose land requests stop
    the agents as SIGINT does.
    """
    from gcs.agents.agent import AgentSettings
    from gcs.agents.neighbours import ChannelConfig, ReportChannel
    from gcs.agents.runner import ThreadAgents
    from gcs.agents.zenoh_security import mission_security
    from gcs.results.logs import tlog_path
    from protocols.codec import AgentReport
    from protocols.mission import load_mission
    from protocols.mission_models import SITL

    mission = load_mission(args.mission)
    sysids: list[int] = args.vehicle
    if len(set(sysids)) != len(sysids):
        raise UserError(f"--vehicle: a system id is given twice in {sysids}.")
    if args.connection and len(args.connection) != len(sysids):
        raise UserError(
            f"--connection given {len(args.connection)} times for {len(sysids)} vehicles: "
            "give one per --vehicle, in the same order, or none."
        )
    connections = args.connection or [mission.vehicle(sysid).connection for sysid in sysids]
    channel = ChannelConfig(  # one configuration for all: the channels share one zenoh session
        mode=mission.zenoh.mode,
        listen=list(mission.zenoh.listen) if not args.zenoh_connect else [],
        connect=args.zenoh_connect or list(mission.zenoh.connect),
        presence_timeout_s=mission.zenoh.presence_timeout_s,
        security=mission_security(mission.zenoh.secrets, args.mission, mission.swarm),
    )
    preflight_timeout_s = (
        AgentSettings.preflight_timeout_s if args.preflight_timeout is None else args.preflight_timeout
    )
    settings = {}
    for sysid, given in zip(sysids, connections, strict=True):
        connection = f"tcp:127.0.0.1:{tcp_port(index_for_system_id(sysid))}" if given == SITL else given
        settings[sysid] = AgentSettings(connection, channel, args.out, preflight_timeout_s)
    stop = threading.Event()

    def request_stop(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    with ReportChannel(mission.swarm, channel, on_land=lambda _reason: stop.set()) as reports:
        agents = ThreadAgents(mission, settings, stop)
        agents.start()
        reported: set[int] = set()
        while True:
            ended = agents.done()
            lines = [dataclasses.asdict(o) for o in agents.outcomes().values()] + [
                {"sysid": sysid, "error": error} for sysid, error in agents.failed().items()
            ]
            for line in lines:
                if line["sysid"] not in reported:
                    reported.add(line["sysid"])
                    print(json.dumps(line), flush=True)
                    if "error" in line:
                        print(f"swarm-gcs agent: error: {line['error']}", file=sys.stderr, flush=True)
                    tlog = str(tlog_path(args.out, line["sysid"]).resolve()) if args.out else ""
                    reports.publish_report(
                        AgentReport(**{**line, "lost": tuple(line.get("lost", ()))}, tlog=tlog)
                    )
            if ended:
                break
            agents.join(_REPORT_POLL_S)
    if agents.failed():
        return 2
    return 0 if all(o.status == "landed" for o in agents.outcomes().values()) else 1
