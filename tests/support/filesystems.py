"""Real filesystems that refuse writes, for tests of run directories: a small tmpfs that fills up,
and a directory mounted read-only.

Both need to mount (root, or CAP_SYS_ADMIN): without it the test is skipped with the reason. A
read-only directory for a user who is not root is ``chmod a-w`` (root ignores permission bits, so
it gets a read-only bind mount instead). Every mount is undone on the way out, however the test
ends.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


def _mount(*args: str) -> None:
    done = subprocess.run(["mount", *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        pytest.skip(
            f"cannot mount here ({done.stderr.strip() or done.returncode}): needs root or CAP_SYS_ADMIN"
        )


def _unmount(point: Path) -> None:
    subprocess.run(["umount", "-l", str(point)], capture_output=True, check=False)


@contextlib.contextmanager
def small_tmpfs(point: Path, size_bytes: int) -> Iterator[Path]:
    """A tmpfs of ``size_bytes`` mounted on ``point`` (created) for the block; skips when it cannot."""
    if os.geteuid() != 0:
        pytest.skip("a small tmpfs needs root (mount -t tmpfs); not root here")
    point.mkdir(parents=True, exist_ok=True)
    _mount("-t", "tmpfs", "-o", f"size={size_bytes}", "tmpfs", str(point))
    try:
        yield point
    finally:
        _unmount(point)


@contextlib.contextmanager
def read_only(directory: Path) -> Iterator[Path]:
    """``directory`` (existing) made read-only for this process for the block."""
    if os.geteuid() != 0:
        mode = directory.stat().st_mode
        directory.chmod(0o555)
        try:
            yield directory
        finally:
            directory.chmod(mode)
        return
    _mount("--bind", str(directory), str(directory))
    try:
        _mount("-o", "remount,ro,bind", str(directory))
        yield directory
    finally:
        _unmount(directory)


def fill(directory: Path, name: str = "ballast") -> int:
    """Write zeros into ``directory/name`` until the filesystem is full; the bytes written."""
    written = 0
    block = bytes(64 * 1024)
    with contextlib.suppress(OSError), (directory / name).open("wb", buffering=0) as file:
        while True:
            written += file.write(block)
    with contextlib.suppress(OSError), (directory / f"{name}-tail").open("wb", buffering=0) as file:
        while file.write(b"\0" * 512):  # the last partial block
            written += 512
    return written
