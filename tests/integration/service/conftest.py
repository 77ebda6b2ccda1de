"""The service as its users run it: ``swarm-gcs serve`` in its own process on a free loopback port,
talked to over real HTTP (urllib) and WebSocket (the websockets client)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from websockets.sync.client import connect

MISSIONS = Path(__file__).parent / "missions"
REPO_MISSIONS = Path(__file__).resolve().parents[3] / "missions"
TOKEN = "service-test-token"
_START_TIMEOUT_S = 30.0


@dataclass
class Answer:
    """An HTTP answer: status and the JSON body (None when it is not JSON)."""

    status: int
    body: object
    text: str


@dataclass
class Service:
    """A running ``swarm-gcs serve`` and how to talk to it."""

    url: str
    runs_dir: Path
    process: subprocess.Popen

    def request(self, method: str, path: str, body: object = None, *, token: str | None = TOKEN) -> Answer:
        """One HTTP request; a JSON body when given; the answer whatever its status."""
        data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
        request = urllib.request.Request(self.url + path, data=data, method=method)
        request.add_header("content-type", "application/json")
        if token is not None:
            request.add_header("authorization", f"Bearer {token}")
        try:
            with urllib.request.urlopen(request, timeout=30) as response:
                status, raw = response.status, response.read()
        except urllib.error.HTTPError as error:
            status, raw = error.code, error.read()
        text = raw.decode(errors="replace")
        try:
            parsed = json.loads(text)
        except ValueError:
            parsed = None
        return Answer(status, parsed, text)

    def frames(self, run_id: str, timeout_s: float = 120.0) -> Iterator[dict]:
        """The run's WebSocket messages (the scene first), until the socket closes after the last frame."""
        with connect(self.url.replace("http", "ws", 1) + f"/api/runs/{run_id}/ws", open_timeout=10) as ws:
            while True:
                try:
                    text = ws.recv(timeout=timeout_s)
                except Exception:  # closed by the service after the last frame
                    return
                yield json.loads(text)


def start_service(runs_dir: Path, missions_dir: Path = MISSIONS, *extra: str) -> Service:
    """Start ``swarm-gcs serve`` on a free port and wait for its address line."""
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs.cli",
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--token",
            TOKEN,
            "--runs",
            str(runs_dir),
            "--missions",
            str(missions_dir),
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    assert process.stdout is not None
    line = process.stdout.readline()
    if "listening on" not in line:
        process.kill()
        raise AssertionError(f"swarm-gcs serve did not start: {line}{process.stdout.read()}")
    url = line.split("listening on ")[1].split("/ ")[0]
    return Service(url, runs_dir, process)


def stop_service(service: Service) -> str:
    """SIGTERM the service (it lands a flying run first) and return what it printed."""
    service.process.terminate()
    try:
        output, _ = service.process.communicate(timeout=_START_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        service.process.kill()
        output, _ = service.process.communicate()
    return output or ""


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    """One service for the module's tests, its runs in a temporary folder."""
    running = start_service(tmp_path_factory.mktemp("service-runs"))
    yield running
    stop_service(running)


def free_port_block(count: int) -> int:
    """A TCP base port P with P, P + 10, ... free on loopback now (the SITL's convention)."""
    for _ in range(50):
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            base = probe.getsockname()[1]
        if base + 10 * count > 65000:
            continue
        try:
            for i in range(count):
                with socket.socket() as other:
                    other.bind(("127.0.0.1", base + 10 * i))
        except OSError:
            continue
        return base
    raise AssertionError("no free block of ports")
