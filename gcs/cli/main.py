"""The `swarm-gcs` command line: one subcommand per job, each registered by the module that owns it."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from protocols.errors import UserError

# Each module named here exposes ``register(subparsers)``, which adds its subcommands and sets
# ``func(args) -> int`` on them. Keeping the table here, and the commands beside the code they
# drive, lets every part own its CLI without this file knowing their options.
COMMAND_MODULES = (
    "sitl.cli",
    "gcs.cli.mission",
    "gcs.cli.run",
    "gcs.cli.plot",
    "gcs.cli.serve",
    "gcs.cli.signing",
)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="swarm-gcs",
        description="Ground control for quadrotor swarms over MAVLink, with a built-in SITL.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one subcommand; user errors and Ctrl-C end with a one-line message, not a traceback."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as error:
        print(f"swarm-gcs {args.command}: error: {error}", file=sys.stderr)
        return error.exit_status
    except KeyboardInterrupt:
        print(f"swarm-gcs {args.command}: interrupted", file=sys.stderr)
        return 130
