"""Helpers for the neighbour-channel integration tests: free loopback ports and peer processes."""

from __future__ import annotations

import json
import os
import queue
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

DRIVER = Path(__file__).with_name("peer_driver.py")
REPO = Path(__file__).resolve().parents[3]
START_TIMEOUT_S = 30.0


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the kernel picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def loopback_endpoint() -> str:
    """A zenoh TCP endpoint on a free loopback port."""
    return f"tcp/127.0.0.1:{free_tcp_port()}"


class PeerProcess:
    """A NeighbourChannel in a child process (``peer_driver.py``), spoken to in JSON lines."""

    def __init__(self, swarm: str, sysid: int, neighbours: list[int], **config: object) -> None:
        options = {"swarm": swarm, "sysid": sysid, "neighbours": neighbours, **config}
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        self.process = subprocess.Popen(
            [sys.executable, str(DRIVER), json.dumps(options)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        self._lines: queue.Queue[str] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.ready = self.answer(START_TIMEOUT_S)

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self._lines.put(line)

    def answer(self, timeout_s: float) -> dict:
        """The next JSON line the child prints, failing the test if none comes within ``timeout_s``."""
        try:
            return json.loads(self._lines.get(timeout=timeout_s))
        except queue.Empty:
            pytest.fail(f"peer process gave no answer within {timeout_s} s (exit code {self.process.poll()})")

    def send(self, **command: object) -> None:
        """Send one command without waiting for its answer."""
        assert self.process.stdin is not None
        self.process.stdin.write(json.dumps(command) + "\n")
        self.process.stdin.flush()

    def call(self, answer_within_s: float = 30.0, **command: object) -> dict:
        """Send one command and return its answer."""
        self.send(**command)
        return self.answer(answer_within_s)

    def kill(self) -> None:
        """SIGKILL the child: no goodbye, as when an agent crashes."""
        self.process.kill()
        self.process.wait(timeout=10)

    def stop(self) -> None:
        """Ask the child to quit, killing it if it does not."""
        if self.process.poll() is None:
            try:
                self.send(op="quit")
                self.process.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self.kill()
        if self.process.stdin is not None:
            self.process.stdin.close()
        if self.process.stdout is not None:
            self.process.stdout.close()


@pytest.fixture
def spawn_peer() -> Iterator:
    """Start peer processes; every one is stopped when the test ends."""
    started: list[PeerProcess] = []

    def spawn(swarm: str, sysid: int, neighbours: list[int], **config: object) -> PeerProcess:
        peer = PeerProcess(swarm, sysid, neighbours, **config)
        started.append(peer)
        return peer

    yield spawn
    for peer in started:
        peer.stop()
