"""The mission schema: the paper's files validate, accessors say what the GCS needs, checks collect."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from protocols.errors import UserError
from protocols.mission import Mission, MissionError, load_mission
from protocols.world import World

MISSIONS_DIR = Path(__file__).resolve().parents[3] / "missions"
MISSION_FILES = sorted(MISSIONS_DIR.glob("*.yaml"))
PAPER_MISSIONS = sorted(MISSIONS_DIR.glob("paper-*.yaml"))

MINIMAL = {
    "swarm": "test",
    "vehicles": [
        {"system_id": 1, "name": "L", "role": "leader", "initial_position_m": [0, 0, 0]},
        {"system_id": 2, "name": "F1", "initial_position_m": [-3, 0, 0], "initial_yaw_deg": 90},
        {"system_id": 3, "name": "F2", "initial_position_m": [-1, -1, 0]},
        {"system_id": 4, "name": "F3", "initial_position_m": [3, -4, 0]},
    ],
    "formations": {"diamond": {"kind": "diamond", "spacing_m": 2, "heading_deg": 90}},
    "reference": {"goal_m": [0, 10, 10]},
}


def with_changes(**changes: object) -> dict:
    """MINIMAL with top-level fields replaced."""
    return {**json.loads(json.dumps(MINIMAL)), **changes}


def write(tmp_path: Path, data: dict, name: str = "mission.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data) if path.suffix == ".yaml" else json.dumps(data))
    return path


def test_the_paper_missions_are_all_there() -> None:
    names = {p.stem for p in PAPER_MISSIONS}
    assert names >= {
        "paper-s1-diamond",
        "paper-s2-wind",
        "paper-s2-turbulence",
        "paper-s3-case1-split",
        "paper-s3-case2-gap",
        "paper-s3-case3-gap-wall",
    }


@pytest.mark.parametrize("path", MISSION_FILES, ids=lambda p: p.stem)
def test_every_mission_file_validates_and_says_what_it_flies(path: Path) -> None:
    mission = load_mission(path)
    assert mission.topology_report().ok
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# ")
    if path.stem.startswith("paper-"):
        assert "paper" in text.split("\n", 1)[0].lower()
        assert "departure" in text.lower()
    else:
        assert "not from the paper" in text.lower()


def test_s1_matches_the_paper_table() -> None:
    mission = load_mission(MISSIONS_DIR / "paper-s1-diamond.yaml")
    assert mission.leader_ids() == (1,)
    starts = {v.system_id: v.initial_position_m for v in mission.vehicles}
    assert starts == {1: (0, 0, 0), 2: (-3, 0, 0), 3: (-1, -1, 0), 4: (3, -4, 0)}
    offsets = {k: v.tolist() for k, v in mission.formation_offsets().items()}
    assert offsets == {1: [0, 0, 0], 2: [-2, -2, 0], 3: [0, -4, 0], 4: [2, -2, 0]}
    assert mission.reference.points_m() == [(0, 10, 10)]


def test_s2_gust_is_within_one_metre_per_second_from_20_to_25_s() -> None:
    for name in ("paper-s2-wind", "paper-s2-turbulence"):
        wind = load_mission(MISSIONS_DIR / f"{name}.yaml").wind
        assert min(g.start_s for g in wind.gusts) == 20.0
        assert max(g.end_s for g in wind.gusts) == 25.0
        assert all(abs(c) <= 1.0 for g in wind.gusts for c in g.peak_mps)
        assert all(any(g.peak_mps[axis] for g in wind.gusts) for axis in range(3))
    turbulence = load_mission(MISSIONS_DIR / "paper-s2-turbulence.yaml").wind.turbulence
    assert turbulence is not None
    assert turbulence.per_vehicle


def test_s3_starts_in_its_diamond_and_the_line_fits_the_gap() -> None:
    for name in ("paper-s3-case1-split", "paper-s3-case2-gap", "paper-s3-case3-gap-wall"):
        mission = load_mission(MISSIONS_DIR / f"{name}.yaml")
        leader = np.array(mission.vehicle(1).initial_position_m)
        for system_id, offset in mission.formation_offsets("diamond").items():
            np.testing.assert_array_equal(mission.vehicle(system_id).initial_position_m, leader + offset)
        line = mission.formation_offsets("line")
        assert all(offset[0] == 0.0 for offset in line.values())


def test_accessors_of_a_minimal_mission() -> None:
    mission = Mission.model_validate(MINIMAL)
    assert mission.default_formation == "diamond"  # the only one
    assert mission.system_ids() == (1, 2, 3, 4)
    assert mission.leader_ids() == (1,)
    offsets = mission.formation_offsets("diamond")
    assert set(offsets) == {1, 2, 3, 4}
    np.testing.assert_array_equal(offsets[1], 0.0)
    assert mission.neighbours() == {i: frozenset({1, 2, 3, 4} - {i}) for i in (1, 2, 3, 4)}
    assert mission.edges() == ((1, 2), (1, 3), (1, 4), (2, 3), (2, 4), (3, 4))
    assert mission.topology_report().lambda2 == pytest.approx(4.0)
    summary = mission.summary()
    assert "\n" not in summary
    for part in ("4 vehicles", "leaders L", "formation diamond", "λ2=4.000", "0 obstacles"):
        assert part in summary
    with pytest.raises(UserError, match="no formation 'wedge'"):
        mission.formation_offsets("wedge")
    with pytest.raises(UserError, match="no vehicle with system id 9"):
        mission.vehicle(9)


def test_world_carries_the_sitl_vehicles_start_poses() -> None:
    data = with_changes(
        obstacles=[{"kind": "circle", "center_m": [20, 20], "radius_m": 2}],
        wind={"constant_mps": [1, 0, 0]},
    )
    data["vehicles"].append(
        {"system_id": 7, "name": "real", "connection": "udpin:0.0.0.0:14550", "initial_position_m": [5, 5, 0]}
    )
    data["vehicle_model"] = {"mass_kg": 1.0, "max_thrust_n": 20.0}
    world = Mission.model_validate(data).world()
    assert isinstance(world, World)
    assert world.initial_positions_m == [(0, 0, 0), (-3, 0, 0), (-1, -1, 0), (3, -4, 0)]
    assert world.initial_yaw_deg == [0, 90, 0, 0]
    assert len(world.obstacles) == 1
    assert world.wind.constant_mps == (1, 0, 0)


def test_vehicle_model_overrides_field_by_field() -> None:
    data = with_changes(vehicle_model={"mass_kg": 0.3, "max_thrust_n": 6.0})
    data["vehicles"][1]["model"] = {"mass_kg": 0.5}
    mission = Mission.model_validate(data)
    assert (mission.model_of(2).mass_kg, mission.model_of(2).max_thrust_n) == (0.5, 6.0)
    assert (mission.model_of(1).mass_kg, mission.model_of(1).max_thrust_n) == (0.3, 6.0)


def test_a_merged_vehicle_model_must_lift_its_vehicle() -> None:
    data = with_changes(vehicle_model={"max_thrust_n": 3.0})
    data["vehicles"][2]["model"] = {"mass_kg": 0.5}
    with pytest.raises(ValidationError, match=r"vehicles\[2\]\.model: max_thrust_n 3.0 N cannot lift"):
        Mission.model_validate(data)


@pytest.mark.parametrize(
    ("topology", "edges"),
    [
        ({"kind": "ring"}, ((1, 2), (1, 4), (2, 3), (3, 4))),
        ({"kind": "edges", "edges": [["L", "F1"], [2, "F2"], ["3", 4]]}, ((1, 2), (2, 3), (3, 4))),
        # Diamond slots L(0,0) F1(-2,-2) F2(2,-2) F3(0,-4): F1 and F2 are each nearest to L and F3.
        ({"kind": "nearest_k", "k": 1}, ((1, 2), (1, 3), (2, 4))),
    ],
)
def test_topologies(topology: dict, edges: tuple) -> None:
    mission = Mission.model_validate(with_changes(topology=topology))
    assert mission.edges() == edges
    assert mission.topology_report().ok


def test_telemetry_rates_merge_over_the_defaults() -> None:
    mission = Mission.model_validate(with_changes(timing={"telemetry_rates_hz": {"HEARTBEAT": 2}}))
    assert mission.timing.telemetry_rates_hz["HEARTBEAT"] == 2.0
    assert mission.timing.telemetry_rates_hz["LOCAL_POSITION_NED"] == 50.0


def test_json_is_accepted_and_keys_may_be_system_ids(tmp_path: Path) -> None:
    data = with_changes(
        formations={
            "wedge": {
                "kind": "custom",
                "offsets_m": {"1": [0, 0, 0], "2": [-1, 1, 0], "3": [-1, -1, 0], "F3": [-2, 0, 0]},
            }
        }
    )
    mission = load_mission(write(tmp_path, data, "mission.json"))
    assert mission.formation_offsets()[3].tolist() == [-1, -1, 0]


def test_a_mission_built_in_code_is_held_to_the_same_checks() -> None:
    data = with_changes(topology={"kind": "edges", "edges": [["L", "F1"], ["F2", "F3"]]})
    with pytest.raises(ValidationError, match="no path to a leader from F2"):
        Mission.model_validate(data)


def test_every_problem_is_reported_at_once(tmp_path: Path) -> None:
    data = with_changes(topology={"kind": "edges", "edges": [["L", "F1"], ["F2", "F3"]]})
    data["vehicles"][3]["initial_position_m"] = [-1, -1.5, 0]
    data["timing"] = {"control_period_us": 20500}
    data["obstacles"] = [{"kind": "circle", "center_m": [0, 12], "radius_m": 2.5}]
    with pytest.raises(MissionError) as caught:
        load_mission(write(tmp_path, data))
    text = str(caught.value)
    assert "4 problems" in text.splitlines()[0]
    for needle in ("no path to a leader", "F3 starts 0.50 m from F2", "control_period_us", "leader's goal"):
        assert needle in text


def test_field_errors_are_all_collected_too(tmp_path: Path) -> None:
    data = with_changes(swarm="has spaces", safety={"max_thrust_fraction": 2})
    data["vehicles"][0]["system_id"] = 0
    with pytest.raises(MissionError) as caught:
        load_mission(write(tmp_path, data))
    paths = [line.split(": ")[1] for line in caught.value.problems]
    assert paths == ["swarm", "vehicles[0].system_id", "safety.max_thrust_fraction"]


def test_models_are_frozen() -> None:
    mission = Mission.model_validate(MINIMAL)
    with pytest.raises(ValidationError):
        mission.swarm = "other"  # type: ignore[misc]


def test_the_json_schema_describes_the_file() -> None:
    schema = Mission.model_json_schema()
    assert set(schema["required"]) == {"swarm", "vehicles", "formations", "reference"}
    assert schema["additionalProperties"] is False
    assert "Vehicle" in schema["$defs"] and "Circle" in schema["$defs"]
    json.dumps(schema)  # serialisable as printed by `swarm-gcs schema`


def test_degrees_in_files_radians_inside() -> None:
    data = with_changes(formations={"line": {"kind": "line", "spacing_m": 3, "heading_deg": 90}})
    offsets = Mission.model_validate(data).formation_offsets()
    np.testing.assert_array_equal(offsets[2], [0.0, -3.0, 0.0])  # 3 m behind, facing north
