"""Per-vehicle MAVLink telemetry logs (``.tlog``) in pymavlink's format, written by the vehicle links.

A tlog is a sequence of records, each an 8-byte big-endian timestamp in microseconds followed by
one raw MAVLink frame, exactly what ``mavfile.setup_logfile`` writes and what
``mavutil.mavlink_connection(path)``, ``mavlogdump.py`` and MAVProxy's tools read. Like pymavlink
we clear the timestamp's two low bits (pymavlink reads them back as a link id).

Why our own writer rather than ``mavfile.setup_logfile``: pymavlink logs only inside
``recv_msg``, which parses byte by byte (about 23k msg/s here); our link frames whole reads itself
(``gcs.vehicle.link``: it decodes only the messages the GCS handles) and never passes through it, so
nothing would be logged. The writer takes each valid frame from the link instead, decoded or not,
and keeps its bytes as received (``get_msgbuf()``), so the log is what the vehicle sent. What the
GCS sent the vehicle (its commands, setpoints and heartbeats, under the GCS's own system id) is
logged too, as written to the link, as MAVProxy's and QGroundControl's tlogs hold both directions:
with both, every frame of the link is accounted for by its sender's sequence numbers, and a tool
replaying the log sees the setpoints that flew the vehicle. Readers keep the vehicle's system id.

Time: the record timestamp comes from an injected clock (wall clock by default, as tlogs
conventionally carry; the supervisor may pass the simulated clock). On the built-in SITL's shared
clock nothing downstream depends on it: the metrics use the messages' own ``time_boot_ms``. With
real autopilots (``run.json`` clock ``gcs``) it is when the GCS received each record, on the clock
``tlog_minus_swarm_us`` relates to the swarm clock, and each vehicle's clock is fitted onto it
(:mod:`gcs.results.clock_fit`): the stamp must then be taken on arrival, by a clock that does not
step.

A write that fails (a full disk, a device error) never reaches the link that called the writer:
a vehicle in flight must not lose its agent because the GCS's disk filled. The writer stops
there, keeps the file as far as it was written, and says why in :attr:`TlogWriter.error`, for
whoever reports the run.
"""

from __future__ import annotations

import contextlib
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import BinaryIO, Protocol

TLOG_SUFFIX = ".tlog"
_TIMESTAMP = struct.Struct(">Q")
_LINK_ID_BITS = 3


class MavlinkFrame(Protocol):
    """What the writer needs of a received frame: a pymavlink message or a link's ``RawFrame``."""

    def get_msgbuf(self) -> bytes | bytearray:
        """The message's raw frame bytes."""

    def get_srcSystem(self) -> int:
        """The sender's MAVLink system id."""

    def get_type(self) -> str:
        """The message name (``BAD_DATA`` for frames that failed to decode)."""


def wall_clock_us() -> int:
    """Microseconds since the Unix epoch: the conventional tlog timestamp."""
    return time.time_ns() // 1000


def tlog_path(run_dir: str | Path, sysid: int) -> Path:
    """Where the log of vehicle ``sysid`` lives in a run directory (``vehicle-<sysid>.tlog``)."""
    return Path(run_dir) / f"vehicle-{sysid}{TLOG_SUFFIX}"


def sysid_of_tlog(path: str | Path) -> int | None:
    """The system id encoded in a tlog file name by :func:`tlog_path`, or None for other names."""
    stem = Path(path).name.removesuffix(TLOG_SUFFIX)
    prefix, _, number = stem.partition("-")
    if prefix != "vehicle" or not number.isdigit() or Path(path).suffix != TLOG_SUFFIX:
        return None
    return int(number)


class TlogWriter:
    """Appends MAVLink frames to one tlog file.

    Args:
        path: the file to create (truncated if it exists; parent directories are created).
        clock_us: returns the timestamp to stamp each record with, in microseconds.
    """

    def __init__(self, path: str | Path, clock_us: Callable[[], int] = wall_clock_us) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = self.path.open("wb")
        self._clock_us = clock_us
        self._lock = threading.Lock()
        self.count = 0
        self.error: str | None = None  # why records stopped being written (module docstring)

    def write(self, msg: MavlinkFrame) -> None:
        """Log one received frame as it arrived; BAD_DATA is skipped, as pymavlink does."""
        if msg.get_type() == "BAD_DATA":
            return
        self.write_frame(self._clock_us(), msg.get_msgbuf())

    def write_sent(self, frame: bytes | bytearray) -> None:
        """Log one frame the GCS wrote to the vehicle, as it left."""
        self.write_frame(self._clock_us(), frame)

    def write_frame(self, t_us: int, frame: bytes | bytearray) -> None:
        """Log one raw MAVLink frame with timestamp ``t_us`` (microseconds, low two bits cleared);
        after a failed write, nothing more (see :attr:`error`). Whole records under a lock: a
        forwarded tool's command may be sent from another thread than the one reading telemetry."""
        record = _TIMESTAMP.pack(int(t_us) & ~_LINK_ID_BITS) + frame
        with self._lock:
            if self.error is not None or self._file.closed:
                return
            try:
                self._file.write(record)
            except OSError as error:
                self._failed(error)
                return
            self.count += 1

    def _failed(self, error: OSError) -> None:
        self.error = (
            f"{self.path}: a write failed after {self.count} records ({error.strerror or error}); "
            "the log is kept up to the last record the disk took"
        )

    def flush(self) -> None:
        """Push buffered records to the operating system (e.g. before reading the file live)."""
        with self._lock:
            if self.error is not None or self._file.closed:
                return
            try:
                self._file.flush()
            except OSError as error:
                self._failed(error)

    def close(self) -> None:
        """Flush and close the file (a failed flush is kept in :attr:`error`); later writes are
        dropped (a link's last frames, sent while the agent ends)."""
        self.flush()
        with self._lock, contextlib.suppress(OSError):  # the flush reported it; the file closes anyway
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()
