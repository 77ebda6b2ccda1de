"""Result files written whole or not at all: a temporary file beside the target, then ``os.replace``.

A run's results (``metrics.json``, ``run.json``, ``outcomes.json``, ``epochs.jsonl``, figures) are
read by other tools while a run is flying and after it (the service, ``swarm-gcs plot``): a full
disk or a crash in the middle of a write must leave the previous version of a file or none, never
a truncated one (``metrics.json`` was left empty on a full disk). The temporary file is in the
same directory, so the rename stays on one filesystem and is atomic; it is flushed to disk with
``fsync`` before the rename, so what the rename publishes is on the disk. Every failure is one
:class:`ResultWriteError` naming the file, and nothing is left behind.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from protocols.errors import UserError

RESULTS_INCOMPLETE_STATUS = 3
"""Exit status of a command whose run or results directory could not be written in full."""


class ResultWriteError(UserError):
    """A result file could not be written (full disk, read-only directory, no directory): the
    run's results are incomplete; the message names the file and the system's reason."""

    exit_status = RESULTS_INCOMPLETE_STATUS


def write_atomic(path: str | Path, write: Callable[[BinaryIO], object]) -> Path:
    """Write a file whole by ``write(file)`` into a temporary file, then rename it over ``path``.

    Raises:
        ResultWriteError: the directory or the disk refused (nothing of the new file is left).
    """
    target = Path(path)
    temporary: Path | None = None
    try:
        # Our own name rather than tempfile's, whose files are private (0600): the umask decides.
        name = f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
        descriptor = os.open(target.parent / name, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        temporary = target.parent / name
        with os.fdopen(descriptor, "wb") as file:
            write(file)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, target)
    except OSError as error:
        if temporary is not None:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
        raise ResultWriteError(f"could not write {target}: {error.strerror or error}.") from None
    return target


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write UTF-8 text whole (:func:`write_atomic`)."""
    data = text.encode("utf-8")
    return write_atomic(path, lambda file: file.write(data))
