"""``swarm-gcs serve``: the ground-control service (HTTP + WebSocket API and the live view page),
long-running, on 127.0.0.1 by default; runs fly on the same supervisor as ``swarm-gcs run``."""

from __future__ import annotations

import argparse
import os
import socket
import sys
from pathlib import Path
from typing import Any

from protocols.errors import UserError

DEFAULT_BIND = "127.0.0.1:8470"
TOKEN_VARIABLE = "SWARM_GCS_TOKEN"


def register(subparsers: Any) -> None:
    """Add the ``serve`` subcommand."""
    serve = subparsers.add_parser(
        "serve",
        help="run the ground-control service: HTTP/WebSocket API and the live view",
        description="Run the ground-control service until Ctrl-C: validate missions, fly one run at a "
        "time (built-in SITL or the mission's vehicles), follow it live in the browser at the "
        "printed address, abort it, read past runs. The API is documented at /openapi.json and /docs. "
        "Starting and aborting need the control token (printed at start); reading is open on this "
        "machine. Ctrl-C lands a flying swarm first.",
    )
    serve.add_argument(
        "--bind",
        default=DEFAULT_BIND,
        metavar="HOST:PORT",
        help=f"where to listen (default {DEFAULT_BIND}; port 0: any)",
    )
    serve.add_argument(
        "--token",
        default=os.environ.get(TOKEN_VARIABLE) or None,
        help=f"the control token (default: ${TOKEN_VARIABLE}, else a new random one, printed)",
    )
    serve.add_argument("--runs", type=Path, default=Path("runs"), help="run directories (default: runs)")
    serve.add_argument(
        "--missions",
        type=Path,
        default=Path("missions"),
        help="missions startable by name (default: missions)",
    )
    serve.add_argument(
        "--live-rate", type=float, default=20.0, metavar="HZ", help="live frames a second (default 20)"
    )
    serve.set_defaults(func=serve_command)


def parse_bind(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT`` too) as a host and a port number.

    Raises:
        UserError: not of that form.
    """
    host, colon, port = text.rpartition(":")
    if not colon or not host or not port.isdigit() or int(port) > 65535:
        raise UserError(f"--bind {text!r} is not HOST:PORT, e.g. 127.0.0.1:8470 (port 0: any free one).")
    return host.strip("[]"), int(port)


def serve_command(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C or SIGTERM (a flying run is aborted and landed first)."""
    import uvicorn

    from gcs.service.api import create_app
    from gcs.service.auth import Access, new_token
    from gcs.service.runs import RunManager

    host, port = parse_bind(args.bind)
    if args.token is not None and len(args.token) < 8:
        raise UserError("--token must be at least 8 characters long.")
    if not 1.0 <= args.live_rate <= 60.0:
        raise UserError("--live-rate must be between 1 and 60 frames a second.")
    token = args.token or new_token()
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    listener = socket.socket(family, socket.SOCK_STREAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        listener.bind((host, port))
    except OSError as error:
        listener.close()
        raise UserError(f"--bind {args.bind}: cannot listen there: {error.strerror}.") from None
    listener.listen(128)
    bound_port = listener.getsockname()[1]
    manager = RunManager(args.runs.resolve(), args.live_rate)
    missions = args.missions.resolve() if args.missions.is_dir() else None
    app = create_app(manager, Access(token), missions)
    shown = f"[{host}]" if family == socket.AF_INET6 else host
    print(
        f"swarm-gcs serve: listening on http://{shown}:{bound_port}/ (API: /openapi.json, /docs)", flush=True
    )
    print(f"swarm-gcs serve: control token {token}", flush=True)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="off", ws_max_size=1 << 20))
    try:
        server.run(sockets=[listener])
    finally:
        active = manager.active()
        if active is not None and active.flying:
            print("swarm-gcs serve: landing the flying run before stopping", file=sys.stderr, flush=True)
            manager.abort(active.run_id)
            if active.thread is not None:
                active.thread.join()
    return 0
