"""One obstacle plan per mission object in a process: the check's, shared by every agent thread."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.flight import switching
from protocols.mission import load_mission

MISSION = Path(__file__).resolve().parents[3] / "missions" / "paper-s3-case1-split.yaml"


def test_a_mission_is_planned_once_and_another_object_again(monkeypatch: pytest.MonkeyPatch) -> None:
    planned = []
    plan_mission = switching.plan_mission

    def counted(*args: object) -> object:
        planned.append(args)
        return plan_mission(*args)

    monkeypatch.setattr(switching, "plan_mission", counted)
    mission = load_mission(MISSION)
    first = switching.mission_plan(mission)
    assert first is not None
    assert switching.mission_plan(mission) is first  # what each agent's construction asks
    assert len(planned) == 1
    again = switching.mission_plan(load_mission(MISSION))  # the same file read again: its own plan
    assert len(planned) == 2 and again == first
