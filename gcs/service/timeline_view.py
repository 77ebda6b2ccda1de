"""``epochs.jsonl`` read back for the view: the epochs announced so far and the phases, in time order.

The supervisor rewrites the file whole at every change (:mod:`gcs.run.timeline`), so a reader can
catch it half written: :class:`TimelineView` keeps the last whole reading and reads again only
when the file changed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from gcs.results.report import EPOCHS_FILENAME


@dataclass(frozen=True)
class Timeline:
    """The epochs (their ``epochs.jsonl`` records) and phases (``(name, t_us)``), by time."""

    epochs: tuple[dict, ...] = ()
    phases: tuple[tuple[str, int], ...] = ()

    def phase_at(self, t_us: int) -> str | None:
        """The phase flown at ``t_us`` (None before the take-off)."""
        current = None
        for name, start_us in self.phases:
            if start_us <= t_us:
                current = name
        return current

    def start_us(self) -> int | None:
        """The take-off step (the run's time zero), or None before the supervisor wrote it."""
        return next((t for name, t in self.phases if name == "takeoff"), None)

    def epoch_at(self, t_us: int) -> dict | None:
        """The record of the epoch in force at ``t_us`` (the first one before its switch)."""
        current = self.epochs[0] if self.epochs else None
        for record in self.epochs:
            if record["time_us"] <= t_us:
                current = record
        return current


def parse_timeline(text: str) -> Timeline:
    """The timeline in ``epochs.jsonl`` text.

    Raises:
        ValueError: a line is not whole JSON (the file is being rewritten).
    """
    records = [json.loads(line) for line in text.splitlines() if line.strip()]
    epochs = sorted((r for r in records if "epoch" in r), key=lambda r: (r["time_us"], r["epoch"]))
    phases = sorted(((r["phase"], r["time_us"]) for r in records if "phase" in r), key=lambda p: p[1])
    return Timeline(tuple(epochs), tuple(phases))


@dataclass
class TimelineView:
    """The timeline of a run directory, read again when the file changes."""

    run_dir: Path
    _stamp: tuple[int, int] | None = None
    _timeline: Timeline = field(default_factory=Timeline)

    def read(self) -> Timeline:
        """The newest whole reading of the run's ``epochs.jsonl`` (empty before it exists)."""
        path = self.run_dir / EPOCHS_FILENAME
        try:
            stat = path.stat()
            stamp = (stat.st_mtime_ns, stat.st_size)
            if stamp != self._stamp:
                self._timeline = parse_timeline(path.read_text())
                self._stamp = stamp
        except (OSError, ValueError, KeyError):
            pass  # not written yet, or caught half written: the last reading stands
        return self._timeline
