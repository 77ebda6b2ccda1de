"""``swarm-gcs sitl``: run N simulated quadrotors, each a MAVLink 2 vehicle on its own port.

Prints one line per vehicle (``vehicle <sysid> tcp:<addr>:<port> [udp:<addr>:<port>]``), then
``ready``, and serves until SIGINT or SIGTERM, which stop it cleanly (exit status 0). A GCS starts
this command as a subprocess and parses those lines; ``--tcp-base-port 0`` gives every vehicle a
free port, which the lines then report.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from types import FrameType
from typing import Any, NoReturn

from protocols.errors import UserError
from protocols.mavlink_profile import DEFAULT_BIND_ADDRESS, MAX_VEHICLES, TCP_BASE_PORT, TCP_PORT_STRIDE
from protocols.mavlink_signing import LinkSigning, load_key
from sitl.clock import ClockMode

_MAX_PORT = 65535


def register(subparsers: Any) -> None:
    """Add the ``sitl`` subcommand to the ``swarm-gcs`` parser."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "sitl",
        help="run simulated quadrotors that speak MAVLink 2",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    parser.add_argument("--count", type=int, default=1, help="number of vehicles (default 1)")
    parser.add_argument("--world", help="world file (YAML or JSON): obstacles, wind, home, start poses")
    parser.add_argument(
        "--clock",
        choices=[mode.value for mode in ClockMode],
        default=ClockMode.LOCKSTEP.value,
        help="lockstep: wait for every offboard vehicle's setpoint each control period (default); "
        "realtime: follow the wall clock",
    )
    parser.add_argument(
        "--speedup",
        type=float,
        default=1.0,
        help="simulated seconds per wall-clock second in real time, and in lockstep while no vehicle "
        "is under offboard control; 'inf' runs as fast as possible (default 1)",
    )
    parser.add_argument(
        "--tcp-base-port",
        type=int,
        default=TCP_BASE_PORT,
        help=f"vehicle i serves TCP on this + {TCP_PORT_STRIDE}·i; 0 picks free ports "
        f"(default {TCP_BASE_PORT})",
    )
    parser.add_argument(
        "--udp-base-port", type=int, help="vehicle i also sends UDP to this + i (e.g. 14540); off by default"
    )
    parser.add_argument("--bind", default=DEFAULT_BIND_ADDRESS, help="address to serve on")
    parser.add_argument("--physics-step-us", type=int, default=2000, help="RK4 step in µs (default 2000)")
    parser.add_argument(
        "--control-period-us",
        type=int,
        default=20000,
        help="simulated time per step and telemetry period in µs, a multiple of the physics step "
        "(default 20000)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the noise and turbulence generators")
    parser.add_argument(
        "--grace-s",
        type=float,
        default=0.5,
        help="lockstep: wall-clock seconds to wait for missing setpoints before advancing (default 0.5)",
    )
    parser.add_argument(
        "--wait-for-clients",
        action="store_true",
        help="start simulated time only once every vehicle has had a client (a GCS whose agents take "
        "different times to connect then finds every vehicle at the same time)",
    )
    parser.add_argument(
        "--silence",
        action="append",
        type=_silence_spec,
        default=[],
        metavar="SYSID@T_S",
        help="fault injection: vehicle SYSID goes silent at simulated time T_S seconds (sends nothing, "
        "ignores what it receives; its physics keeps running); repeatable",
    )
    parser.add_argument(
        "--signing-key",
        action="append",
        type=_signing_key_spec,
        default=[],
        metavar="[SYSID=]FILE",
        help="MAVLink 2 signing: vehicle SYSID (every vehicle without SYSID=) signs what it sends with "
        "the key in FILE (32 raw bytes, 64 hex digits or a passphrase, private to its owner) and "
        "refuses badly signed and replayed frames; repeatable",
    )
    parser.add_argument(
        "--signing-required",
        nargs="*",
        type=int,
        metavar="SYSID",
        help="the signing vehicles SYSID ... (all of them if none is named) also refuse unsigned "
        "frames and MAVLink 1; otherwise they accept them",
    )
    parser.error = _one_line_error  # type: ignore[method-assign]
    parser.set_defaults(func=run)


def _one_line_error(message: str) -> NoReturn:
    print(f"swarm-gcs sitl: error: {message}", file=sys.stderr)
    sys.exit(2)


def _silence_spec(text: str) -> tuple[int, int]:
    """``SYSID@T_S`` as ``(sysid, t_us)``."""
    sysid_text, at, seconds_text = text.partition("@")
    try:
        sysid, seconds = int(sysid_text), float(seconds_text)
    except ValueError:
        sysid, seconds = 0, math.nan
    if not at or sysid < 1 or not (math.isfinite(seconds) and seconds >= 0.0):
        raise argparse.ArgumentTypeError(
            f"--silence {text!r}: expected SYSID@SECONDS, e.g. 3@12.5 (a system id >= 1, a time >= 0)"
        )
    return sysid, round(seconds * 1e6)


def _signing_key_spec(text: str) -> tuple[int | None, str]:
    """``[SYSID=]FILE`` as ``(sysid or None for every vehicle, path)``."""
    sysid_text, equals, path = text.partition("=")
    if not equals or not sysid_text.isdigit():
        return None, text
    if not path or int(sysid_text) < 1:
        raise argparse.ArgumentTypeError(f"--signing-key {text!r}: expected [SYSID=]FILE, e.g. 2=key.bin")
    return int(sysid_text), path


def _signing(args: argparse.Namespace) -> dict[int, LinkSigning]:
    """Each signing vehicle's key (loaded) and whether it refuses unsigned frames.

    Raises:
        UserError: a key file that cannot be used (naming it), a vehicle that does not exist.
    """
    paths: dict[int, str] = {}
    for sysid, path in args.signing_key:
        for one in range(1, args.count + 1) if sysid is None else [sysid]:
            if one > args.count:
                raise UserError(f"--signing-key: there is no vehicle {one} (--count {args.count}).")
            paths[one] = path
    required = set(paths) if args.signing_required == [] else set(args.signing_required or ())
    for sysid in required - set(paths):
        raise UserError(f"--signing-required {sysid}: vehicle {sysid} has no --signing-key.")
    keys = {path: load_key(path) for path in set(paths.values())}
    return {
        sysid: LinkSigning(keys[path], link_id=0, accept_unsigned=sysid not in required)
        for sysid, path in paths.items()
    }


def _check_arguments(args: argparse.Namespace) -> None:
    if not 1 <= args.count <= MAX_VEHICLES:
        raise UserError(f"--count must be from 1 to {MAX_VEHICLES} (one system id each), got {args.count}.")
    if not args.speedup > 0.0:
        raise UserError(f"--speedup must be positive (or inf), got {args.speedup}.")
    if not (args.grace_s > 0.0 and math.isfinite(args.grace_s)):
        raise UserError(f"--grace-s must be a positive number of seconds, got {args.grace_s}.")
    if args.physics_step_us <= 0 or args.control_period_us <= 0:
        raise UserError("--physics-step-us and --control-period-us must be positive.")
    if args.control_period_us % args.physics_step_us:
        raise UserError(
            f"--control-period-us ({args.control_period_us}) must be a whole number of physics steps "
            f"(--physics-step-us {args.physics_step_us})."
        )
    sysids = [sysid for sysid, _ in args.silence]
    for sysid in sysids:
        if sysid > args.count:
            raise UserError(f"--silence: there is no vehicle {sysid} (--count {args.count}).")
    if len(set(sysids)) != len(sysids):
        raise UserError("--silence: each vehicle may be silenced once.")
    last_tcp = args.tcp_base_port + TCP_PORT_STRIDE * (args.count - 1)
    if args.tcp_base_port and not (args.tcp_base_port > 0 and last_tcp <= _MAX_PORT):
        raise UserError(
            f"--tcp-base-port {args.tcp_base_port} puts {args.count} vehicles outside ports 1–{_MAX_PORT}."
        )
    if args.udp_base_port is not None and not (0 < args.udp_base_port <= _MAX_PORT - args.count + 1):
        raise UserError(
            f"--udp-base-port {args.udp_base_port} puts {args.count} vehicles outside ports 1–{_MAX_PORT}."
        )


def run(args: argparse.Namespace) -> int:
    """Build the simulator from the arguments, print the endpoints and serve until stopped."""
    _check_arguments(args)
    signing = _signing(args)
    from sitl.factory import build_simulator

    simulator = build_simulator(
        count=args.count,
        world_path=args.world,
        clock=ClockMode(args.clock),
        speedup=args.speedup,
        grace_s=args.grace_s,
        bind_address=args.bind,
        tcp_base_port=args.tcp_base_port,
        udp_base_port=args.udp_base_port,
        physics_step_us=args.physics_step_us,
        control_period_us=args.control_period_us,
        seed=args.seed,
        silence=dict(args.silence),
        wait_for_clients=args.wait_for_clients,
        signing=signing,
    )
    stop_requested = False

    def request_stop(_signum: int, _frame: FrameType | None) -> None:
        nonlocal stop_requested
        stop_requested = True

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        with simulator:
            for line in simulator.endpoint_lines():
                print(line)
            print("ready", flush=True)
            simulator.run(lambda: stop_requested)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
