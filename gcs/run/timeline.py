"""The run's epoch and phase timeline as the supervisor writes it (``epochs.jsonl``, schema in
:mod:`gcs.results.report`).

Kept in memory and rewritten whole at every change (a few dozen lines), because a hold changes the
past of the file: epochs announced for switches the holding swarm never made are dropped, and the
``land`` phase moves to when the swarm really descends.
"""

from __future__ import annotations

import json
from pathlib import Path

from gcs.results.files import write_text_atomic
from gcs.results.report import HOLD_PHASE, LAND_PHASE
from protocols.codec import FormationEpoch


def epoch_record(
    epoch: FormationEpoch, offsets_track: dict | None = None, settled_t_us: int | None = None
) -> dict:
    """The ``epochs.jsonl`` record of an epoch.

    ``offsets_track`` gives the slots of an epoch whose offsets move once formed (see
    ``PhaseSchedule.offsets_track``), so that formation errors are judged against them;
    ``settled_t_us`` when its transition is over (``PhaseSchedule.settled_t_us``), so that its
    steady figures and the verdict wait for it.
    """
    extra = {} if offsets_track is None else {"offsets_track": offsets_track}
    if settled_t_us is not None:
        extra["settled_us"] = settled_t_us
    return {
        "time_us": epoch.switch_t_us,
        "epoch": epoch.epoch,
        "formation": epoch.formation,
        "offsets_enu_m": {str(k): list(v) for k, v in sorted(epoch.offsets_enu_m.items())},
        "team_of": {str(k): v for k, v in sorted(epoch.team_of.items())},
        "leader_of_team": {str(k): v for k, v in sorted(epoch.leader_of_team.items())},
        "cause": epoch.cause,
        **extra,
    }


class Timeline:
    """``epochs.jsonl`` of one run, written through at every change.

    Args:
        path: the file (created or overwritten now).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.records: list[dict] = []
        self._write()

    def add_epoch(
        self, epoch: FormationEpoch, offsets_track: dict | None = None, settled_t_us: int | None = None
    ) -> None:
        """Record a formation epoch (see :func:`epoch_record`)."""
        self.records.append(epoch_record(epoch, offsets_track, settled_t_us))
        self._write()

    def add_phase(self, name: str, t_us: int) -> None:
        """Record the start of a phase (``takeoff``, ``cruise``, ``hold``, ``land``)."""
        self.records.append({"time_us": t_us, "phase": name})
        self._write()

    def hold(self, hold: FormationEpoch, land_t_us: int | None) -> None:
        """Record a hold: drop the epochs numbered before it that would switch after it and the
        planned landing, add the ``hold`` phase, and the ``land`` phase at ``land_t_us`` (None: the
        flight goes on, a later program records its own landing)."""
        self.records = [
            r
            for r in self.records
            if not ("epoch" in r and r["epoch"] < hold.epoch and r["time_us"] > hold.switch_t_us)
            and r.get("phase") != LAND_PHASE
        ]
        self.add_epoch(hold)
        self.add_phase(HOLD_PHASE, hold.switch_t_us)
        if land_t_us is not None:
            self.add_phase(LAND_PHASE, land_t_us)

    def _write(self) -> None:
        ordered = sorted(self.records, key=lambda r: r["time_us"])
        write_text_atomic(self.path, "".join(json.dumps(r) + "\n" for r in ordered))
