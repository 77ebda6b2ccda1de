"""run.json and outcomes.json: written and read back, older run directories, clear errors."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from gcs.results.run_info import (
    BUILTIN_LOCKSTEP,
    AgentResult,
    RunInfo,
    read_outcomes,
    read_run_info,
    write_outcomes,
    write_run_info,
)
from protocols.errors import UserError
from protocols.frames import GeoPoint

REAL = RunInfo(
    clock="gcs",
    tlog_minus_swarm_us=1_765_000_000_000_000,
    positions="global",
    origin=GeoPoint(43.5453, 1.3675, 160.0),
    energy=None,
    autopilots={1: "ardupilot", 2: "px4", 3: "builtin_sitl"},
)


@pytest.mark.parametrize("info", [REAL, BUILTIN_LOCKSTEP])
def test_run_info_reads_back_as_written(tmp_path: Path, info: RunInfo) -> None:
    path = write_run_info(tmp_path / "run", info)
    assert path == tmp_path / "run" / "run.json"
    assert read_run_info(tmp_path / "run") == info


def test_the_file_is_the_documented_object(tmp_path: Path) -> None:
    document = json.loads(write_run_info(tmp_path, REAL).read_text(encoding="utf-8"))
    assert document == {
        "schema": 1,
        "clock": "gcs",
        "tlog_minus_swarm_us": 1_765_000_000_000_000,
        "swarm_rate": 1.0,
        "positions": "global",
        "origin": {"lat_deg": 43.5453, "lon_deg": 1.3675, "alt_m": 160.0},
        "energy": None,
        "autopilots": {"1": "ardupilot", "2": "px4", "3": "builtin_sitl"},
    }


def test_a_run_directory_without_run_json_is_the_builtin_sitl_in_lockstep(tmp_path: Path) -> None:
    info = read_run_info(tmp_path)
    assert (info.clock, info.positions, info.energy) == ("vehicle", "local", "rotor_pwm")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"clock": "wall"}, r"clock is 'wall'"),
        ({"tlog_minus_swarm_us": None}, r"tlog_minus_swarm_us must be an integer"),
        ({"tlog_minus_swarm_us": 1.5}, r"tlog_minus_swarm_us is 1\.5, not an integer"),
        ({"origin": None}, r"origin must be given"),
        ({"origin": {"lat_deg": 43.0, "lon_deg": 1.0}}, r"origin has missing keys \['alt_m'\]"),
        ({"origin": {"lat_deg": 95.0, "lon_deg": 1.0, "alt_m": 0.0}}, r"not a latitude"),
        ({"energy": "esc_telemetry"}, r"energy is 'esc_telemetry'"),
        ({"autopilots": {"one": "px4"}}, r"key 'one' is not a system id"),
        ({"autopilots": {"1": "betaflight"}}, r"autopilots\.1 is 'betaflight'"),
        ({"schema": 2}, r"schema is 2"),
        ({"colour": "red"}, r"unknown keys \['colour'\]"),
    ],
)
def test_a_malformed_run_json_is_a_user_error_naming_the_file_and_field(
    tmp_path: Path, change: dict, message: str
) -> None:
    document = json.loads(write_run_info(tmp_path, REAL).read_text(encoding="utf-8"))
    (tmp_path / "run.json").write_text(json.dumps({**document, **change}), encoding="utf-8")
    with pytest.raises(UserError, match=message) as raised:
        read_run_info(tmp_path)
    assert str(tmp_path / "run.json") in str(raised.value)


def test_a_run_json_that_is_not_json_names_the_file(tmp_path: Path) -> None:
    (tmp_path / "run.json").write_text("{clock: gcs", encoding="utf-8")
    with pytest.raises(UserError, match=r"run\.json: not a readable JSON file"):
        read_run_info(tmp_path)


def test_outcomes_read_back_by_system_id_and_are_none_when_absent(tmp_path: Path) -> None:
    assert read_outcomes(tmp_path) is None
    outcomes = {
        2: AgentResult("link_lost", "vehicle 2: no telemetry for 2.0 s", False),
        1: AgentResult("landed", "mission flown", True),
    }
    write_outcomes(tmp_path, outcomes)
    assert read_outcomes(tmp_path) == dict(sorted(outcomes.items()))
    assert list(read_outcomes(tmp_path)) == [1, 2]


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ([], "a JSON object by system id"),
        ({"1": {"status": "landed", "reason": ""}}, r"agent 1 has missing keys \['landed'\]"),
        ({"1": {"status": "landed", "reason": "", "landed": "yes"}}, r"agent 1\.landed is \"yes\""),
    ],
)
def test_malformed_outcomes_are_a_user_error_naming_the_file(
    tmp_path: Path, document: object, message: str
) -> None:
    (tmp_path / "outcomes.json").write_text(json.dumps(document), encoding="utf-8")
    with pytest.raises(UserError, match=message) as raised:
        read_outcomes(tmp_path)
    assert str(tmp_path / "outcomes.json") in str(raised.value)


def test_a_faster_swarm_clock_is_kept_and_a_missing_rate_reads_as_one(tmp_path: Path) -> None:
    fast = dataclasses.replace(REAL, swarm_rate=2.0)
    assert read_run_info(write_run_info(tmp_path, fast).parent) == fast
    document = json.loads((tmp_path / "run.json").read_text(encoding="utf-8"))
    del document["swarm_rate"]
    (tmp_path / "run.json").write_text(json.dumps(document), encoding="utf-8")
    assert read_run_info(tmp_path).swarm_rate == 1.0
