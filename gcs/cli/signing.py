"""`swarm-gcs signing`: give a mission's vehicles their signing keys (gcs/vehicle/signing_setup.py)."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from typing import TYPE_CHECKING

from protocols.errors import UserError

if TYPE_CHECKING:
    from protocols.mission import Mission

DEFAULT_TIMEOUT_S = 10.0


def _set_up(args: argparse.Namespace) -> int:
    """Send each chosen vehicle its key over its mission connection (or ``--connection``) and
    wait for its signed heartbeat; a line per vehicle, exit 1 if any did not take."""
    from gcs.vehicle.link import VehicleLink, link_signing, mission_signing
    from gcs.vehicle.router import Router
    from gcs.vehicle.signing_setup import set_up_signing
    from protocols.mission import load_mission
    from protocols.mission_models import SITL

    if not (args.timeout > 0.0 and math.isfinite(args.timeout)):
        raise UserError(f"--timeout must be a positive number of seconds, got {args.timeout}")
    mission = load_mission(args.mission)
    chosen = _chosen(mission, args.vehicles)
    if args.connection is not None and len(chosen) != 1:
        raise UserError("--connection is one vehicle's: name that vehicle with one --vehicle SYSID")
    failed = False
    for sysid in chosen:
        vehicle = mission.vehicle(sysid)
        name = f"vehicle {sysid} ({vehicle.name})"
        connection = args.connection or vehicle.connection
        if mission_signing(mission, sysid) is None:
            print(f"{name}: no signing in the mission (autopilot.signing or its own signing); left alone")
            continue
        if connection == SITL:
            print(f"{name}: the built-in SITL takes its key from the mission when a run starts; left alone")
            continue
        signing = link_signing(mission, sysid)
        assert signing is not None  # mission_signing said there is a key
        link = VehicleLink(connection, name=name, signing=dataclasses.replace(signing, accept_unsigned=True))
        try:
            set_up_signing(link, Router(link, sysid), signing.key, name=name, timeout_s=args.timeout)
        except UserError as error:
            print(error, file=sys.stderr)
            failed = True
            continue
        finally:
            link.close()
        print(f"{name}: key set over {connection}; its heartbeats now come signed with the mission's key")
    return 1 if failed else 0


def _chosen(mission: Mission, refs: list[int] | None) -> list[int]:
    """The system ids to set up: those named (each must be in the mission), else every vehicle."""
    ids = mission.system_ids()
    if not refs:
        return list(ids)
    unknown = [ref for ref in refs if ref not in ids]
    if unknown:
        raise UserError(f"--vehicle {unknown[0]}: no vehicle with that system id in the mission {list(ids)}")
    return refs


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``signing`` subcommand."""
    parser = subparsers.add_parser(
        "signing",
        help="give the mission's vehicles their MAVLink 2 signing keys",
        description="Send each vehicle of the mission whose link is signed its key (SETUP_SIGNING, as "
        "MAVProxy's 'signing setup' does) and wait until its heartbeats come signed with it. A vehicle "
        "that already holds another key takes a new one only over a link it trusts: connect over USB "
        "(ArduPilot's SERIAL0) with --connection. Exit 1 if a key did not take.",
    )
    parser.add_argument("mission", help="mission file (YAML or JSON)")
    parser.add_argument(
        "--vehicle",
        dest="vehicles",
        type=int,
        action="append",
        metavar="SYSID",
        help="only this vehicle (repeatable; default: every vehicle of the mission)",
    )
    parser.add_argument(
        "--connection",
        metavar="URL",
        help="connect here instead of the mission's connection (e.g. the USB port; needs one --vehicle)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        metavar="S",
        help="seconds to wait for each vehicle's heartbeat signed with its key "
        f"(default {DEFAULT_TIMEOUT_S:g})",
    )
    parser.set_defaults(func=_set_up)
