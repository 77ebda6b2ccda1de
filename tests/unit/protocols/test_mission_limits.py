"""Hostile mission and world files: each is refused with one clear line, fast and in little memory.

The inputs are those of issue 12's attack on the loader (a "billion laughs" file, ``/dev/zero``,
nesting thousands deep, a 100 MB comment, a FIFO nobody writes to, absurd numbers) and a fuzz of
mission documents, which may load or be refused with a UserError, and nothing else.
"""

from __future__ import annotations

import copy
import json
import os
import tracemalloc
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocols.errors import UserError
from protocols.mission import load_mission
from protocols.mission_file import MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES
from protocols.world import load_world

S1 = Path(__file__).parents[3] / "missions" / "paper-s1-diamond.yaml"
_LAUGHS = 'a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n' + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join([f'*{chr(97 + i)}'] * 9)}]\n" for i in range(8)
)
# A loader that waits on a FIFO or reads 100 MB hangs: that fails here by the timeout. How fast a
# refusal comes is no test's business on a shared host (the slowest, just-within, takes 0.75 s of
# CPU on a quiet one and took 2.2 s on a loaded CI machine).
pytestmark = pytest.mark.timeout(60)


def _refusal(path: Path | str, load=load_mission) -> str:
    """The loader's refusal of ``path``: a UserError whose one line starts with the path."""
    with pytest.raises(UserError) as caught:
        load(path)
    message = str(caught.value)
    assert message.startswith(str(path))
    return message


def _s1() -> dict:
    return yaml.safe_load(S1.read_text(encoding="utf-8"))


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (_LAUGHS, f"more than {MAX_NODES} values"),
        ("a: &a [*a]\n", "alias *a names a node that contains it"),
        ("a: " + "[" * 3000 + "]" * 3000 + "\n", "nest"),
        ("a: " + "[" * 100_000 + "]" * 100_000 + "\n", "nest"),
        ("".join("  " * i + f"k{i}:\n" for i in range(MAX_DEPTH + 5)), f"deeper than {MAX_DEPTH} levels"),
        ("swarm: 2024-13-45\n", "a value cannot be read (month must be in 1..12)"),
        ("swarm: " + "9" * 5000 + "\n", "a value cannot be read"),
        ("- 1\n" * 140_000, "larger than"),
        ("- 1\n" * 99_000, "top level must be a mapping"),
        ("vehicles:\n" + "  - {a: 1, b: [1, 2]}\n" * 20_000, f"more than {MAX_NODES} values"),
    ],
    ids=[
        "laughs",
        "recursive",
        "deep-3000",
        "deep-100000",
        "deep-block",
        "date",
        "bigint",
        "long",
        "just-within",
        "wide",
    ],
)
def test_yaml_beyond_a_limit_is_refused_on_one_line(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "hostile.yaml"
    path.write_text(text, encoding="utf-8")
    message = _refusal(path)
    assert expected in message
    assert "\n" not in message


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[" * 100_000 + "]" * 100_000, f"deeper than {MAX_DEPTH} levels"),
        ("[" * 5000 + "]" * 5000, f"deeper than {MAX_DEPTH} levels"),
        ('{"a": "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[\\""}', "top level"),
        ('{"swarm": ' + "9" * 5000 + "}", "a value cannot be read"),
    ],
    ids=["deep-100000", "deep-5000", "brackets-in-a-string", "bigint"],
)
def test_json_beyond_a_limit_is_refused_on_one_line(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "hostile.json"
    path.write_text(text, encoding="utf-8")
    message = _refusal(path)
    assert expected in message or "the mission is not valid" in message


def test_a_100_mb_comment_is_refused_without_reading_it(tmp_path: Path) -> None:
    path = tmp_path / "comment.yaml"
    with path.open("w", encoding="utf-8") as stream:
        stream.write("#")
        stream.truncate(100 << 20)  # a sparse file: 100 MB of NULs after the '#'
    tracemalloc.start()
    try:
        assert "larger than" in _refusal(path)
        _, peak_bytes = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak_bytes < 4 * MAX_FILE_BYTES


@pytest.mark.parametrize("load", [load_mission, load_world], ids=["mission", "world"])
def test_fifos_devices_and_directories_are_refused_without_waiting(tmp_path: Path, load) -> None:
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    assert "is a FIFO" in _refusal(fifo, load)
    assert "is a directory" in _refusal(tmp_path, load)
    assert "is a device" in _refusal("/dev/zero", load)
    assert "is a device" in _refusal("/dev/null", load)


def test_a_world_file_has_the_same_limits(tmp_path: Path) -> None:
    path = tmp_path / "world.yaml"
    path.write_text(_LAUGHS, encoding="utf-8")
    assert "values" in _refusal(path, load_world)
    path.write_text("obstacles: [{kind: circle, center_m: [0, 0], radius_m: 1e308}]\n", encoding="utf-8")
    message = _refusal(path, load_world)
    assert "obstacles.0" in message
    assert "radius_m: Input should be less than or equal to 10000" in message


def _set(data: dict, path: tuple, value: object) -> dict:
    """A copy of ``data`` with the value at ``path`` replaced (missing mappings on the way added)."""
    document = copy.deepcopy(data)
    holder = document
    for part in path[:-1]:
        holder = holder.setdefault(part, {}) if isinstance(holder, dict) else holder[part]
    holder[path[-1]] = value
    return document


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        (("reference", "cruise_speed_mps"), 1e308, "reference.cruise_speed_mps"),
        (("reference", "climb_speed_mps"), 1e6, "reference.climb_speed_mps"),
        (("reference", "goal_m"), [1e308, 0, 5], "reference.goal_m[0]"),
        (("vehicles", 1, "initial_position_m"), [0, 1e308, 0], "vehicles[1].initial_position_m[1]"),
        (("formations", "diamond", "spacing_m"), 1e308, "spacing_m"),
        (("timing", "physics_step_us"), 1, "timing.physics_step_us"),
        (("timing", "control_period_us"), 10**30, "timing.control_period_us"),
        (("timing", "time_limit_s"), 1e308, "timing.time_limit_s"),
        (("timing", "speed_up"), 1e308, "timing.speed_up"),
        (("timing", "seed"), 2**80, "timing.seed"),
        (("timing", "telemetry_rates_hz"), {"ATTITUDE": 1e308}, "timing.telemetry_rates_hz.ATTITUDE"),
        (("safety", "link_loss_timeout_s"), 1e308, "safety.link_loss_timeout_s"),
        (("safety", "neighbour_max_age_s"), 1e308, "safety.neighbour_max_age_s"),
        (("safety", "hold_s"), 1e308, "safety.hold_s"),
        (("safety", "min_separation_m"), 1e308, "safety.min_separation_m"),
        (("safety", "max_touchdown_speed_mps"), 1e308, "safety.max_touchdown_speed_mps"),
        (("gains", "position", "k7"), 1e308, "gains.position.k7"),
        (("gains", "formation", "eta_mps2"), 1e308, "gains.formation.eta_mps2"),
        (("wind", "constant_mps"), [1e308, 0, 0], "wind.constant_mps[0]"),
        (("home", "alt_m"), 1e308, "home.alt_m"),
        (("planner", "detection_range_m"), 1e308, "planner.detection_range_m"),
        (("zenoh", "presence_timeout_s"), 1e308, "zenoh.presence_timeout_s"),
        (("frame", "start_tolerance_m"), 1e308, "frame.start_tolerance_m"),
        (("autopilot", "readiness_timeout_s"), 1e308, "autopilot.readiness_timeout_s"),
        (("topology",), {"kind": "nearest_k", "k": 10**6}, "topology.k"),
        (("faults",), [{"vehicle": 2, "silent_at_s": 1e308}], "faults[0].silent_at_s"),
        (
            ("obstacles",),
            [{"kind": "circle", "center_m": [0, 0], "radius_m": 1e308}],
            "obstacles[0].radius_m",
        ),
        (("vehicles", 0, "initial_yaw_deg"), 1e308, "vehicles[0].initial_yaw_deg"),
    ],
)
def test_absurd_numbers_are_refused_naming_the_field(
    tmp_path: Path, path: tuple, value: object, field: str
) -> None:
    document = _s1()
    if path[0] == "formations":
        path = ("formations", next(iter(document["formations"])), path[-1])
    target = tmp_path / "absurd.json"
    target.write_text(json.dumps(_set(document, path, value)), encoding="utf-8")
    message = _refusal(target)
    assert field in message


def test_the_shipped_missions_are_within_every_limit() -> None:
    for path in sorted(S1.parent.glob("*.yaml")):
        load_mission(path)


_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 1e-300, 0, -1, 1, 2.5, 255, 65536, 2**31, 2**63]),
    st.text(max_size=20),
    st.sampled_from(["sitl", "leader", "follower", "circle", "nearest_k", "diamond", "L", "F1"]),
)
_VALUES = st.recursive(
    _SCALARS,
    lambda children: st.one_of(
        st.lists(children, max_size=4), st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)


def _paths(value: object, prefix: tuple = ()) -> list[tuple]:
    """Every path into a document (mapping keys and list indices)."""
    found = [prefix] if prefix else []
    if isinstance(value, dict):
        for key, item in value.items():
            found += _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            found += _paths(item, (*prefix, index))
    return found


def _exercise(path: Path) -> None:
    """Load a mission and use what ``run`` uses first; only UserError may come out."""
    try:
        mission = load_mission(path)
        mission.summary()
        mission.world()
        mission.formation_offsets()
        mission.silences()
        int(mission.timing.time_limit_s * 1e6 // mission.timing.control_period_us)
    except UserError as error:
        assert str(error)


_S1_DATA = _s1()


@settings(max_examples=300, deadline=2000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_mission_documents_load_or_are_user_errors(tmp_path: Path, data: st.DataObject) -> None:
    document = _S1_DATA
    for _ in range(data.draw(st.integers(min_value=1, max_value=4))):
        path = data.draw(st.sampled_from(_paths(document) or [("swarm",)]))
        document = _set(document, path, data.draw(_VALUES))
    target = tmp_path / "fuzz.yaml"
    target.write_text(yaml.safe_dump(document), encoding="utf-8")
    _exercise(target)


_S1_TEXT = S1.read_bytes()


@settings(max_examples=300, deadline=2000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    edits=st.lists(
        st.tuples(st.integers(min_value=0, max_value=len(_S1_TEXT) - 1), st.binary(min_size=0, max_size=4)),
        min_size=1,
        max_size=6,
    )
)
def test_mutated_mission_bytes_load_or_are_user_errors(
    tmp_path: Path, edits: list[tuple[int, bytes]]
) -> None:
    text = bytearray(_S1_TEXT)
    for offset, replacement in edits:
        text[offset : offset + len(replacement) or offset + 1] = replacement
    target = tmp_path / "mutated.yaml"
    target.write_bytes(bytes(text))
    _exercise(target)
