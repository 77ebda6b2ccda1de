"""Every bad mission fixture is refused with a UserError that names its problem.

Each file under bad_missions/ states what its error must say in ``# expect:`` comment lines
(several lines must all appear). JSON has no comments, so its expectations are listed here.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from protocols.errors import UserError
from protocols.mission import MissionError, load_mission

BAD_DIR = Path(__file__).parent / "bad_missions"
BAD_MISSIONS = sorted(p for p in BAD_DIR.iterdir() if p.suffix in {".yaml", ".json"})
MISSING = BAD_DIR / "no-such-mission.yaml"
NOT_YAML_EXPECTATIONS = {
    "json_syntax_error.json": ["json_syntax_error.json:2: not valid JSON"],
}


def expectations(path: Path) -> list[str]:
    """The text a fixture's error must contain."""
    if path.name in NOT_YAML_EXPECTATIONS:
        return NOT_YAML_EXPECTATIONS[path.name]
    found = [
        line.removeprefix("# expect:").strip()
        for line in path.read_text(encoding="utf-8").splitlines()
        if line.startswith("# expect:")
    ]
    assert found, f"{path.name} states no expectation"
    return found


def test_there_are_at_least_twenty_distinct_bad_missions() -> None:
    assert len(BAD_MISSIONS) >= 20
    assert len({p.read_bytes() for p in BAD_MISSIONS}) == len(BAD_MISSIONS)


@pytest.mark.parametrize("path", BAD_MISSIONS, ids=lambda p: p.stem)
def test_bad_mission_is_refused_with_its_problem_named(path: Path) -> None:
    with pytest.raises(UserError) as caught:
        load_mission(path)
    message = str(caught.value)
    assert str(path) in message.splitlines()[0]
    for expected in expectations(path):
        assert expected in message


def test_a_missing_file_is_a_user_error() -> None:
    with pytest.raises(UserError, match="no such mission file"):
        load_mission(MISSING)


def test_every_problem_line_names_the_file_and_its_line() -> None:
    with pytest.raises(MissionError) as caught:
        load_mission(BAD_DIR / "duplicate_system_id.yaml")
    assert len(caught.value.problems) == 2
    for line in caught.value.problems:
        assert line.startswith(f"{BAD_DIR / 'duplicate_system_id.yaml'}:")
        assert line.split(":")[1].isdigit()
