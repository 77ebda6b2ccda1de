"""Cross-field checks of protocols/mission_checks.py on missions written the way a user would."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from protocols.mission import Mission, MissionError, load_mission

MISSIONS = Path(__file__).resolve().parents[2] / "scenarios" / "missions"


def test_a_formation_whose_slots_are_closer_than_the_minimum_separation_is_refused() -> None:
    with pytest.raises(MissionError) as refused:
        load_mission(MISSIONS / "tight-line-no-obstacles.yaml")
    lines = [line for line in refused.value.problems if "formations.abreast" in line]
    # Three neighbouring pairs at 0.77 m: each named (the others are 1.54 m and more apart).
    assert len(lines) == 3, refused.value.problems
    assert "the slots of A and B are 0.77 m apart; safety.min_separation_m is 1.5 m" in lines[0]


def test_every_formation_is_checked_not_only_the_default() -> None:
    document = yaml.safe_load((MISSIONS / "tight-line-no-obstacles.yaml").read_text())
    document["formations"] = {
        "abreast": {"kind": "abreast", "spacing_m": 2.0},
        "line": {
            "kind": "custom",
            "offsets_m": {"A": [0, 0, 0], "B": [-2, 0, 0], "C": [-4, 0, 0], "D": [-4, 0, 1.0]},
        },
    }
    document["default_formation"] = "abreast"
    with pytest.raises(ValueError, match=r"formations\.line: the slots of C and D are 1\.00 m apart"):
        Mission.model_validate(document)


def test_slots_at_the_minimum_separation_pass() -> None:
    document = yaml.safe_load((MISSIONS / "tight-line-no-obstacles.yaml").read_text())
    document["formations"]["abreast"]["spacing_m"] = 1.5
    assert Mission.model_validate(document).default_formation == "abreast"
