"""World files: every obstacle and wind form loads, and every bad file is a UserError naming the field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pydantic import ValidationError

from protocols.errors import UserError
from protocols.world import Circle, Gust, Polygon, Segment, World, load_world

GOOD_YAML = """
obstacles:
  - {kind: circle, center_m: [50, 50], radius_m: 10}
  - {kind: segment, start_m: [40, 35], end_m: [60, 35], thickness_m: 0.5, height_m: 8}
  - kind: polygon
    vertices_m: [[0, 0], [4, 0], [4, 4], [2, 2], [0, 4]]
wind:
  constant_mps: [1, 0, 0]
  gusts:
    - {start_s: 20, end_s: 25, peak_mps: [1, 1, 1], shape: one_minus_cosine}
  turbulence: {intensity_mps: [0.5, 0.5, 0.2]}
home: {lat_deg: 48.0, lon_deg: 2.0, alt_m: 100}
initial_positions_m: [[0, 0, 0], [-3, 0, 0]]
initial_yaw_deg: [0, 90]
"""


def _write(tmp_path: Path, text: str, name: str = "world.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_a_full_world_file_loads(tmp_path: Path) -> None:
    world = load_world(_write(tmp_path, GOOD_YAML))
    circle, segment, polygon = world.obstacles
    assert isinstance(circle, Circle) and circle.radius_m == 10.0 and circle.height_m is None
    assert isinstance(segment, Segment) and segment.thickness_m == 0.5 and segment.height_m == 8.0
    assert isinstance(polygon, Polygon) and len(polygon.vertices_m) == 5
    assert world.wind.gusts[0].shape == "one_minus_cosine"
    assert world.wind.turbulence is not None and world.wind.turbulence.per_vehicle
    assert world.initial_yaw_deg == [0.0, 90.0]


def test_json_and_an_empty_file_load(tmp_path: Path) -> None:
    data = {"obstacles": [{"kind": "circle", "center_m": [1, 2], "radius_m": 3}]}
    assert load_world(_write(tmp_path, json.dumps(data), "world.json")).obstacles[0].center_m == (1.0, 2.0)
    assert load_world(_write(tmp_path, "", "empty.yaml")) == World()


def test_world_models_are_frozen() -> None:
    with pytest.raises(ValidationError):
        Circle(center_m=(0, 0), radius_m=1).radius_m = 2  # type: ignore[misc]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("obstacles:\n  - {kind: circle, center_m: [0, 0], radius_m: -1}\n", "obstacles.0.circle.radius_m"),
        ("obstacles:\n  - {kind: circle, center_m: [0, 0], radius: 1}\n", "obstacles.0.circle.radius"),
        ("obstacles:\n  - {kind: blob, center_m: [0, 0]}\n", "obstacles.0"),
        ("obstacles:\n  - {kind: polygon, vertices_m: [[0, 0], [1, 1]]}\n", "obstacles.0.polygon.vertices_m"),
        ("obstacles:\n  - {kind: polygon, vertices_m: [[0, 0], [3, 2], [3, 0], [0, 3]]}\n", "not simple"),
        ("obstacles:\n  - {kind: polygon, vertices_m: [[0, 0], [1, 1], [2, 2]]}\n", "zero area"),
        ("obstacles:\n  - {kind: segment, start_m: [1, 1], end_m: [1, 1]}\n", "obstacles.0.segment"),
        (
            "obstacles:\n  - {kind: circle, center_m: [.nan, 0], radius_m: 1}\n",
            "obstacles.0.circle.center_m.0",
        ),
        ("wind:\n  gusts:\n    - {start_s: 25, end_s: 20, peak_mps: [1, 1, 1]}\n", "wind.gusts.0"),
        ("wind:\n  gusts:\n    - {start_s: 20, end_s: 25, peak_mps: [1, 1]}\n", "wind.gusts.0.peak_mps"),
        ("wind:\n  gusts:\n    - {start_s: 20, end_s: 25, peak_mps: [1, 1, 1], shape: square}\n", "shape"),
        ("wind:\n  turbulence: {intensity_mps: [-1, 0, 0]}\n", "wind.turbulence.intensity_mps"),
        ("wind:\n  turbulence: {intensity_mps: [1, 1, 1], length_scale_m: [0, 1, 1]}\n", "length_scale_m"),
        ("home: {lat_deg: 91, lon_deg: 0, alt_m: 0}\n", "home.lat_deg"),
        ("initial_positions_m: [[0, 0, 0]]\ninitial_yaw_deg: [0, 1]\n", "initial_yaw_deg has 2 entries"),
        ("color: red\n", "color"),
        ("initial_positions_m: [[0, 0, 0], [1, 0, -2]]\n", "vehicle 1 starts below the ground"),
    ],
)
def test_bad_fields_are_user_errors_naming_the_file_and_field(
    tmp_path: Path, text: str, expected: str
) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(UserError) as caught:
        load_world(path)
    message = str(caught.value)
    assert message.startswith(str(path))
    assert expected in message
    assert "\n" not in message


@pytest.mark.parametrize(
    ("text", "expected"),
    [("obstacles: [\n  {kind: circle\n", "line"), ("- 1\n- 2\n", "top level must be a mapping")],
)
def test_unparsable_files_are_user_errors(tmp_path: Path, text: str, expected: str) -> None:
    with pytest.raises(UserError, match=expected):
        load_world(_write(tmp_path, text))


def test_a_missing_file_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(UserError, match=r"nowhere\.yaml: cannot read"):
        load_world(tmp_path / "nowhere.yaml")


def test_gust_models_check_their_own_fields() -> None:
    with pytest.raises(ValidationError, match="end_s"):
        Gust(start_s=5.0, end_s=5.0, peak_mps=(1.0, 0.0, 0.0))
