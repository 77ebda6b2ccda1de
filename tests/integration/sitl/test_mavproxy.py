"""MAVProxy, an unmodified third-party GCS, connects to the SITL, sets GUIDED by name and arms.

MAVProxy reads commands from stdin only in its interactive mode (``--daemon`` ignores stdin), so it
runs interactively with a pipe for stdin; its output is read on a thread and matched line by line.
"""

from __future__ import annotations

import queue
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from protocols.mavlink_profile import CopterMode
from tests.integration.sitl.conftest import TIMEOUT_S

pytestmark = pytest.mark.integration

_MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))


class _Console:
    """MAVProxy's stdin and a queue of its output lines."""

    def __init__(self, process: subprocess.Popen[str]) -> None:
        self._process = process
        self._lines: queue.Queue[str] = queue.Queue()
        self.transcript: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self._process.stdout is not None
        for line in self._process.stdout:
            self._lines.put(line)

    def close(self) -> None:
        """Stop MAVProxy, let the reader drain its output to the end, then close the pipes.

        Closing stdout while the reader still iterates over it would raise in the reader's thread.
        """
        assert self._process.stdin is not None and self._process.stdout is not None
        self._process.stdin.close()  # end of input: MAVProxy's console exits on it
        self._process.terminate()
        try:
            self._process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:  # it sometimes ignores SIGTERM while connecting
            self._process.kill()
            self._process.wait(timeout=TIMEOUT_S)
        self._reader.join(timeout=TIMEOUT_S)
        self._process.stdout.close()

    def send(self, command: str) -> None:
        assert self._process.stdin is not None
        self._process.stdin.write(command + "\n")
        self._process.stdin.flush()

    def expect(self, text: str, timeout_s: float = TIMEOUT_S) -> str:
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                line = self._lines.get(timeout=remaining)
            except queue.Empty:
                break
            self.transcript.append(line)
            if text in line:
                return line
        pytest.fail(f"MAVProxy never printed {text!r}; it printed:\n{''.join(self.transcript)}")


def test_mavproxy_connects_sets_guided_by_name_and_arms(sitl_factory: Any, tmp_path: Path) -> None:
    if not Path(_MAVPROXY).exists():
        pytest.fail("MAVProxy is part of the test extra; install it with pip install -e '.[test]'")
    running = sitl_factory(1, speedup=5.0)
    process = subprocess.Popen(
        [sys.executable, _MAVPROXY, f"--master=tcp:127.0.0.1:{running.tcp_port(0)}", "--no-state"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=tmp_path,
    )
    console = _Console(process)
    try:
        console.expect("online system 1")
        console.expect("Mode LOITER")
        console.expect("parameters")  # MAVFTP refused, then the parameter protocol
        console.send("mode GUIDED")
        console.expect("Mode GUIDED")
        console.send("arm throttle")
        console.expect("ARMED")
        console.send("status LOCAL_POSITION_NED")
        console.expect("LOCAL_POSITION_NED {time_boot_ms")
        wire = running.sim.wire
        assert wire is not None
        assert wire.armed[0]
        assert wire.custom_mode[0] == CopterMode.GUIDED
    finally:
        console.close()
