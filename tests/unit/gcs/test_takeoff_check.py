"""The take-off check: pairs whose paths from their starts to their first slots come too close."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from gcs.cli.main import main
from gcs.flight.mission_check import checked_plan
from gcs.flight.takeoff_check import takeoff_problems
from protocols.errors import UserError
from protocols.mission import Mission

# A user's 2×3 grid on a ring (slots at y = 0 and y = −3), its second column written at y = +3:
# b, d and f each fly through a, c and e on the way to their slots. Flown, it collided 0.9 s
# after the start ("Crash: collided with vehicle 5") while check said ok.
CROSSING = {
    "swarm": "ring-grid",
    "vehicles": [
        {"system_id": 1, "name": "a", "role": "leader", "initial_position_m": [0, 0, 0]},
        {"system_id": 2, "name": "b", "initial_position_m": [0, 3, 0]},
        {"system_id": 3, "name": "c", "initial_position_m": [-3, 0, 0]},
        {"system_id": 4, "name": "d", "initial_position_m": [-3, 3, 0]},
        {"system_id": 5, "name": "e", "initial_position_m": [-6, 0, 0]},
        {"system_id": 6, "name": "f", "initial_position_m": [-6, 3, 0]},
    ],
    "formations": {"grid": {"kind": "grid", "spacing_m": 3.0, "columns": 2}},
    "topology": {"kind": "ring"},
    "reference": {"waypoints_m": [[20, 0, 6], [20, 25, 6]], "climb_altitude_m": 6},
    "safety": {"min_separation_m": 1.5},
}


def _with_second_column_at(y_m: float) -> dict:
    doc = copy.deepcopy(CROSSING)
    for vehicle in doc["vehicles"][1::2]:
        vehicle["initial_position_m"][1] = y_m
    return doc


def test_crossing_take_off_paths_are_refused_pair_by_pair() -> None:
    problems = takeoff_problems(Mission.model_validate(CROSSING), None)
    pairs = [problem.split(":")[0] for problem in problems]
    assert sorted(pairs) == ["vehicles a and b", "vehicles c and d", "vehicles e and f"]
    assert all("take-off paths" in p and "below safety.min_separation_m 1.5 m" in p for p in problems)


def test_starts_beside_their_slots_pass() -> None:
    assert takeoff_problems(Mission.model_validate(_with_second_column_at(-3.0)), None) == []


def test_the_rotating_frame_is_what_is_checked() -> None:
    """Under rotate_with_heading the first slots are turned with the path: a column standing north
    of its leader is fine when the formation turns north, and crosses when the file's frame is used."""
    doc = copy.deepcopy(CROSSING)
    doc["vehicles"] = doc["vehicles"][:2]
    doc["vehicles"][1]["initial_position_m"] = [-3.0, 0.0, 0.0]  # behind the leader, flying east
    doc["formations"] = {"pair": {"kind": "custom", "offsets_m": {"a": [0, 0, 0], "b": [3, 0, 0]}}}
    doc["reference"] = {"goal_m": [20, 0, 6]}
    assert takeoff_problems(Mission.model_validate(doc), None)  # b must pass through a
    doc["rotate_with_heading"] = True
    doc["vehicles"][0]["initial_yaw_deg"] = 180.0  # the frame starts turned: slot b lies west
    assert takeoff_problems(Mission.model_validate(doc), None) == []


def test_checked_plan_raises_a_user_error_naming_the_source() -> None:
    with pytest.raises(UserError, match=r"^mine.yaml: take-off: vehicles [ace] and [bdf]: their take-off"):
        checked_plan(Mission.model_validate(CROSSING), "mine.yaml")


def test_check_refuses_it_without_a_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "crossing.yaml"
    path.write_text(yaml.safe_dump(CROSSING))
    assert main(["check", str(path)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "take-off: vehicles e and f" in captured.err and "Traceback" not in captured.err
