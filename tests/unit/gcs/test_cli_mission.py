"""`swarm-gcs check` and `swarm-gcs schema`, in process through gcs.cli.main and once as a subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli.main import main
from tests.unit.protocols.test_mission import PAPER_MISSIONS
from tests.unit.protocols.test_mission_bad import BAD_MISSIONS, MISSING, expectations


@pytest.mark.parametrize("path", PAPER_MISSIONS, ids=lambda p: p.stem)
def test_check_prints_ok_and_a_summary(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"ok {path}"
    assert "vehicles" in out[1] and "λ2=" in out[1] and "obstacle" in out[1]


@pytest.mark.parametrize("path", [*BAD_MISSIONS, MISSING], ids=lambda p: p.stem)
def test_check_refuses_a_bad_mission(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(path)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "Traceback" not in captured.err
    for expected in expectations(path) if path.exists() else ["no such mission file"]:
        assert expected in captured.err


def test_check_reports_every_file_and_fails_if_any_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(PAPER_MISSIONS[0]), str(BAD_MISSIONS[0])]) == 1
    captured = capsys.readouterr()
    assert f"ok {PAPER_MISSIONS[0]}" in captured.out
    assert str(BAD_MISSIONS[0]) in captured.err


def test_schema_prints_json_schema(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["title"] == "swarm-gcs mission"
    assert "vehicles" in schema["properties"]


def test_the_real_command_line() -> None:
    """One subprocess for every file: good ones print ok, each bad one its problem, no traceback."""
    command = [
        sys.executable,
        "-m",
        "gcs.cli",
        "check",
        *map(str, PAPER_MISSIONS),
        *map(str, BAD_MISSIONS),
        str(MISSING),
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 1
    assert "Traceback" not in result.stderr
    assert sum(line.startswith("ok ") for line in result.stdout.splitlines()) == len(PAPER_MISSIONS)
    for path in BAD_MISSIONS:
        for expected in expectations(path):
            assert expected in result.stderr
    assert "no such mission file" in result.stderr


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda d: d.setdefault("zenoh", {}).update(secrets="no-such-secrets.yaml"), "no-such-secrets.yaml"),
        (
            lambda d: d["autopilot"].update(signing={"key_file": "/nonexistent/swarm.key"}),
            "/nonexistent/swarm.key",
        ),
    ],
    ids=["zenoh-secrets", "signing-key"],
)
def test_check_loads_the_credentials_a_run_would(
    edit: object, expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A secrets or key file that does not load is refused by check, as run would refuse it."""
    import yaml

    document = yaml.safe_load(PAPER_MISSIONS[0].read_text())
    document.setdefault("autopilot", {})
    edit(document)
    path = tmp_path / "credentials.yaml"
    path.write_text(yaml.safe_dump(document))
    assert main(["check", str(path)]) == 1
    captured = capsys.readouterr()
    assert expected in captured.err and "Traceback" not in captured.err
    assert len(captured.err.strip().splitlines()) == 1
