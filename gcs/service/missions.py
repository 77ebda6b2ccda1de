"""Missions as the service takes them: by name from its missions folder, or as the text of a file
sent with the request; checked with the very messages ``swarm-gcs check`` prints.

A mission sent as text is written to a file first (the mission loader reads files, with line
numbers), and its error messages name it as the client named it, not by the service's copy.
"""

from __future__ import annotations

import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from gcs.flight.mission_check import checked_plan
from protocols.errors import UserError
from protocols.mission import load_mission

_FILE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,120}\.(yaml|yml|json)$")


@dataclass(frozen=True)
class StagedMission:
    """A mission file the service can load: where it is and how messages name it."""

    path: Path
    shown_as: str
    staged: bool = False

    def discard(self) -> None:
        """Remove the service's copy of a mission sent as text (once nothing will read it)."""
        if self.staged:
            shutil.rmtree(self.path.parent, ignore_errors=True)

    def shown(self, text: str) -> str:
        """``text`` with the service's copy named as the client named the mission."""
        return text.replace(str(self.path), self.shown_as)


def list_missions(missions_dir: Path | None) -> list[str]:
    """The mission files in the service's missions folder (none without one)."""
    if missions_dir is None or not missions_dir.is_dir():
        return []
    return sorted(p.name for p in missions_dir.iterdir() if _FILE_NAME.match(p.name) and p.is_file())


def stage(
    missions_dir: Path | None, staging_dir: Path, *, name: str | None, text: str | None, file_name: str
) -> StagedMission:
    """The mission a request names: ``name`` in the missions folder, or ``text`` saved as ``file_name``.

    Raises:
        UserError: neither or both given, a name that is no mission file of the folder, or a bad
            file name.
    """
    if (name is None) == (text is None):
        raise UserError(
            "give the mission either by 'name' (a file of the missions folder) or as 'yaml' text."
        )
    if name is not None:
        if name not in list_missions(missions_dir):
            raise UserError(
                f"no mission named {name!r} in the missions folder (GET /api/missions lists them)."
            )
        assert missions_dir is not None
        path = missions_dir / name
        return StagedMission(path, f"{missions_dir.name}/{name}")
    if not _FILE_NAME.match(file_name):
        raise UserError(f"file_name {file_name!r} is not a plain file name ending in .yaml, .yml or .json.")
    staging_dir.mkdir(parents=True, exist_ok=True)
    path = Path(tempfile.mkdtemp(dir=staging_dir)) / file_name  # one folder per request: no races
    assert text is not None
    path.write_text(text)
    return StagedMission(path, file_name, staged=True)


def check_mission(mission: StagedMission) -> dict:
    """What ``swarm-gcs check`` says of the mission, as data.

    Returns:
        ``{"ok": True, "summary", "plan", "messages"}`` (``plan`` None without obstacles;
        ``messages`` the lines ``check`` prints) or ``{"ok": False, "errors": [one line each]}``.
    """
    try:
        loaded = load_mission(mission.path)
        plan = checked_plan(loaded, str(mission.path), mission.path)
    except UserError as error:
        return {"ok": False, "errors": mission.shown(str(error)).splitlines()}
    summary = loaded.summary()
    plan_line = None
    if plan is not None:
        phases = " -> ".join(phase.formation for phase in plan.phases)
        plan_line = (
            f"plan: {phases}; path {plan.cost_m:.1f} m flown in all, min clearance "
            f"{plan.min_clearance_m:.2f} m, min separation {plan.min_separation_m:.2f} m"
        )
    messages = [f"ok {mission.shown_as}", f"   {summary}"] + ([f"   {plan_line}"] if plan_line else [])
    return {"ok": True, "summary": summary, "plan": plan_line, "messages": messages}
