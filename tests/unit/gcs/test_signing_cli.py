"""`swarm-gcs signing`'s refusals and what it leaves alone, before any link is opened."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli.main import main

S1 = Path(__file__).resolve().parents[3] / "missions" / "paper-s1-diamond.yaml"


def test_vehicles_the_mission_does_not_sign_are_left_alone(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["signing", str(S1)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4 and all("no signing in the mission" in line for line in lines)


@pytest.mark.parametrize(
    ("arguments", "says"),
    [
        (["--vehicle", "9"], "--vehicle 9: no vehicle with that system id in the mission [1, 2, 3, 4]"),
        (["--connection", "tcp:127.0.0.1:5760"], "--connection is one vehicle's"),
        (["--timeout", "nan"], "--timeout must be a positive number of seconds, got nan"),
    ],
)
def test_bad_arguments_are_one_line_naming_the_option(
    arguments: list[str], says: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["signing", str(S1), *arguments]) == 2
    err = capsys.readouterr().err
    assert err.startswith("swarm-gcs signing: error: ") and says in err and "Traceback" not in err
