"""The run directory, checked and claimed before anything takes off; a run never reuses another's.

A run's logs are the only record of a flight: the metrics are computed from them, so a directory
that mixes two runs' logs (the same ``--out`` given twice deleted the first run's tlogs and wrote
the second's beside its metrics) loses one flight and misreports the other. The rule, for
``swarm-gcs run`` and ``swarm-gcs serve`` alike:

- a directory that holds any file of a run (:data:`RUN_FILES`, ``vehicle-*.tlog``) is never
  written into again: ``run`` refuses it with one line naming it and what to do (another
  ``--out``, or move that run away), and changes nothing in it; ``serve`` names every run afresh
  (``<time>-<mission>``, then ``-2``, ``-3``...) and claims the name by creating its directory;
- an empty directory, or one holding only other files, is used as it is;
- before take-off the directory must be a directory (not a file), writable (a file is created and
  removed), and have room for at least :func:`required_bytes`: every vehicle's telemetry at the
  mission's rates for the time limit and the preflight, plus :data:`RESULTS_ALLOWANCE_BYTES`;
- the mission's copy (``mission.yaml``) is created exclusively (``O_EXCL``), which is what claims
  the directory: of two runs started on one directory at once, one gets it, the other is refused.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

from gcs.results.logs import TLOG_SUFFIX
from gcs.results.report import EPOCHS_FILENAME, METRICS_FILENAME, MISSION_FILENAME
from gcs.results.run_info import OUTCOMES_FILENAME, RUN_INFO_FILENAME
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import GCS_HEARTBEAT_PERIOD_S
from protocols.mission import Mission

RUN_FILES = (
    MISSION_FILENAME,
    RUN_INFO_FILENAME,
    OUTCOMES_FILENAME,
    EPOCHS_FILENAME,
    METRICS_FILENAME,
    "service.json",
    "sitl.log",
    "world.json",
)
"""Names whose presence says a directory holds a run (besides any ``vehicle-*.tlog``)."""

TLOG_RECORD_OVERHEAD_BYTES = 8 + 12
"""A tlog record beyond its payload: the 8-byte stamp, MAVLink 2's 10-byte header and 2-byte CRC."""

RESULTS_ALLOWANCE_BYTES = 8 * 2**20
"""Room for what is not telemetry: metrics, figures (0.17 MB for the paper's S1), the SITL's
log, the epochs; measured well below this."""

_UNKNOWN_PAYLOAD_BYTES = 255  # a rate the dialect cannot size: MAVLink 2's largest payload


def run_files_in(directory: Path) -> list[str]:
    """The run files a directory holds (names, tlogs last), empty when it holds none."""
    found = [name for name in RUN_FILES if (directory / name).exists()]
    tlogs = sorted(p.name for p in directory.glob(f"vehicle-*{TLOG_SUFFIX}"))
    return found + tlogs


def _payload_bytes(message_name: str) -> int:
    message_id = getattr(mavlink, f"MAVLINK_MSG_ID_{message_name}", None)
    message_type = None if message_id is None else mavlink.mavlink_map.get(message_id)
    return _UNKNOWN_PAYLOAD_BYTES if message_type is None else int(message_type.unpacker.size)


def _sent_hz(mission: Mission) -> list[tuple[str, float]]:
    """What the GCS sends each vehicle, logged beside its telemetry (:mod:`gcs.results.logs`): a
    setpoint every control period, and its heartbeat."""
    return [
        ("SET_ATTITUDE_TARGET", 1e6 / mission.timing.control_period_us),
        ("HEARTBEAT", 1.0 / GCS_HEARTBEAT_PERIOD_S),
    ]


def required_bytes(mission: Mission, duration_s: float) -> int:
    """The least free space a run of ``duration_s`` seconds needs (module docstring), in bytes.

    Every vehicle's telemetry at the mission's ``timing.telemetry_rates_hz`` and what the GCS sends
    it (a setpoint a control period, a heartbeat a second), each message at its full payload (with
    extensions: MAVLink 2 trims trailing zeros, so real records are no larger), for
    ``duration_s``, plus :data:`RESULTS_ALLOWANCE_BYTES`. At the default rates that is 12.6 kB a
    second per vehicle (a lockstep S1 logged 10.9 kB/s: 590 kB per vehicle for 54 s of log); the
    paper's S1 (4 vehicles, a 60 s limit, 32 s of preflight) needs 13.0 MB by this rule, and its
    run directory holds 2.5 MB.
    """
    logged_hz = [*mission.timing.telemetry_rates_hz.items(), *_sent_hz(mission)]
    per_vehicle_bps = sum(
        rate_hz * (TLOG_RECORD_OVERHEAD_BYTES + _payload_bytes(name)) for name, rate_hz in logged_hz
    )
    telemetry = per_vehicle_bps * len(mission.vehicles) * duration_s
    return int(telemetry) + RESULTS_ALLOWANCE_BYTES


def _megabytes(count: int) -> str:
    return f"{count / 1e6:.1f} MB"


def _refuse_if_unusable(directory: Path, need: int) -> None:
    """Raise a one-line UserError when the existing ``directory`` cannot take a run."""
    if not directory.is_dir():
        raise UserError(f"run directory {directory} is not a directory: give a directory for the run.")
    held = run_files_in(directory)
    if held:
        shown = ", ".join(held[:4]) + (f" and {len(held) - 4} more" if len(held) > 4 else "")
        raise UserError(
            f"run directory {directory} holds a run already ({shown}): give another directory "
            "(--out), or move that run away first; nothing in it was changed."
        )
    probe = directory / f".swarm-gcs-write-probe.{os.getpid()}"
    try:
        probe.touch(exist_ok=False)
    except OSError as error:
        raise UserError(
            f"run directory {directory} is not writable ({_why(error)}): give a "
            "directory this user can write."
        ) from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
    free = shutil.disk_usage(directory).free
    if free < need:
        raise UserError(
            f"run directory {directory} has {_megabytes(free)} free, and this run needs at least "
            f"{_megabytes(need)} (every vehicle's telemetry for the time limit and preflight, and the "
            "results): free some space or give another directory."
        )


def prepare_run_directory(directory: Path, mission_path: Path, mission: Mission, duration_s: float) -> Path:
    """Check and claim a run directory before take-off, and copy the mission into it (module docstring).

    Args:
        directory: the run directory (created with its parents when missing).
        mission_path: the mission file, copied as ``mission.yaml``.
        mission: the mission loaded from it (vehicles and telemetry rates size the run).
        duration_s: how long the run may last, seconds: its time limit and preflight.

    Returns:
        The directory.

    Raises:
        UserError: it is a file, holds a run, cannot be created or written, or has no room; one line
            naming the directory and what to do.
    """
    need = required_bytes(mission, duration_s)
    if directory.exists() and not directory.is_dir():
        _refuse_if_unusable(directory, need)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UserError(
            f"run directory {directory} cannot be created ({_why(error)}): give a "
            "directory this user can write."
        ) from None
    _refuse_if_unusable(directory, need)
    _claim(directory, mission_path)
    return directory


def _claim(directory: Path, mission_path: Path) -> None:
    """Create ``mission.yaml`` exclusively with the mission's bytes (the claim), or refuse."""
    copy = directory / MISSION_FILENAME
    try:
        source = mission_path.read_bytes()
        descriptor = os.open(copy, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except FileExistsError:
        raise UserError(
            f"run directory {directory} was claimed by another run meanwhile: give another directory (--out)."
        ) from None
    except OSError as error:
        raise UserError(f"run directory {directory}: cannot copy the mission in ({_why(error)}).") from None
    try:
        with os.fdopen(descriptor, "wb") as file:
            file.write(source)
            file.flush()
            os.fsync(file.fileno())
    except OSError as error:
        with contextlib.suppress(OSError):
            copy.unlink()
        raise UserError(f"run directory {directory}: cannot copy the mission in ({_why(error)}).") from None


def _why(error: OSError) -> str:
    """The system's words for an error ("No space left on device")."""
    return error.strerror or str(error)
