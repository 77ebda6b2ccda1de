"""The service's API over real HTTP and WebSocket against real lockstep runs (built-in SITL, agents,
zenoh): start, follow to the end, results; abort lands the swarm; bad missions and bad requests get
clear 4xx answers; a request without the token changes nothing."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.integration.service.conftest import MISSIONS, Service

pytestmark = pytest.mark.integration

SHORT = "short-diamond.yaml"
SYSIDS = {1, 2, 3, 4}


def _run_dirs(service: Service) -> set[str]:
    return {p.name for p in service.runs_dir.iterdir() if not p.name.startswith(".")}


def test_the_api_is_documented_and_the_page_served(service: Service) -> None:
    openapi = service.request("GET", "/openapi.json").body
    assert isinstance(openapi, dict)
    for path in ("/api/missions/check", "/api/runs", "/api/runs/{run_id}", "/api/runs/{run_id}/abort"):
        assert path in openapi["paths"]
    page = service.request("GET", "/")
    assert page.status == 200 and "/static/view.js" in page.text
    assert service.request("GET", "/static/view.js").status == 200
    assert service.request("GET", "/api/missions").body["missions"] == [SHORT]


def test_check_says_what_swarm_gcs_check_says(service: Service) -> None:
    answer = service.request("POST", "/api/missions/check", {"name": SHORT})
    assert answer.status == 200 and answer.body["ok"]
    printed = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "check", str(MISSIONS / SHORT)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert answer.body["messages"][1:] == printed.splitlines()[1:]  # the first names the file as given


def test_a_bad_mission_gets_422_with_every_problem_by_line(service: Service) -> None:
    text = (MISSIONS / SHORT).read_text().replace("cruise_speed_mps: 1.0", "cruise_speed_mps: -1")
    answer = service.request("POST", "/api/missions/check", {"yaml": text, "file_name": "mine.yaml"})
    assert answer.status == 422
    assert any(
        line.strip().startswith("mine.yaml:") and "cruise_speed_mps" in line for line in answer.body["errors"]
    )
    before = _run_dirs(service)
    started = service.request("POST", "/api/runs", {"yaml": text})
    assert started.status == 422 and not started.body["detail"]["ok"]
    assert _run_dirs(service) == before


@pytest.mark.parametrize(
    "case",
    [
        ("POST", "/api/missions/check", {"name": "nope.yaml"}, 400, "no mission named 'nope.yaml'"),
        ("POST", "/api/missions/check", {"name": SHORT, "yaml": "x"}, 400, "either by 'name'"),
        ("POST", "/api/missions/check", {"yaml": "x", "file_name": "../x.yaml"}, 400, "plain file name"),
        ("POST", "/api/missions/check", b"{not json", 422, "JSON"),
        ("POST", "/api/runs", {"name": SHORT, "agents": "bogus"}, 400, "agents must be"),
        ("POST", "/api/runs", {"name": SHORT, "colour": "red"}, 422, "colour"),
        ("GET", "/api/runs/no-such-run", None, 404, "no run 'no-such-run'"),
        ("POST", "/api/runs/no-such-run/abort", None, 404, "no run 'no-such-run'"),
        ("GET", "/api/runs/no-such-run/replay", None, 404, "no run"),
    ],
)
def test_bad_requests_get_a_clear_4xx(service: Service, case: tuple[str, str, object, int, str]) -> None:
    method, path, body, status, words = case
    answer = service.request(method, path, body)
    assert answer.status == status, answer.text
    assert words in answer.text


@pytest.mark.parametrize("token", [None, "wrong-token-0000"])
def test_control_without_the_token_changes_nothing(service: Service, token: str | None) -> None:
    before = _run_dirs(service)
    started = service.request("POST", "/api/runs", {"name": SHORT}, token=token)
    assert started.status == 401 and "token" in started.body["detail"]
    assert service.request("GET", "/api/health").body["flying"] is None
    assert _run_dirs(service) == before


def test_a_run_started_followed_to_the_end_and_its_results(service: Service) -> None:
    started = service.request("POST", "/api/runs", {"name": SHORT})
    assert started.status == 201, started.text
    run_id = started.body["id"]
    second = service.request("POST", "/api/runs", {"name": SHORT})
    assert second.status == 409 and "one run at a time" in second.body["detail"]
    assert service.request("POST", f"/api/runs/{run_id}/abort", token=None).status == 401

    messages = list(service.frames(run_id))
    assert messages[0]["type"] == "scene" and {v["sysid"] for v in messages[0]["scene"]["vehicles"]} == SYSIDS
    frames = [m for m in messages if m["type"] == "frame"]
    phases = [f["phase"] for f in frames]
    assert {"preflight", "takeoff", "land"} <= set(phases) and phases[-1] == "done"
    highest = max(
        (f for f in frames if len(f["vehicles"]) == 4),
        key=lambda f: min(v["pos_m"][2] for v in f["vehicles"]),
    )
    assert highest["phase"] == "takeoff"  # the mission's phase from the take-off to the landing
    for vehicle in highest["vehicles"]:
        assert vehicle["pos_m"][2] > 2.5 and vehicle["armed"] and vehicle["mode"] == "GUIDED"
        assert vehicle["link"] == "ok" and vehicle["team"] == 0
        assert vehicle["leader"] == (vehicle["sysid"] == 1)
        assert vehicle["error_m"] is None if vehicle["leader"] else vehicle["error_m"] < 0.5
    last = frames[-1]
    assert last["status"] == "ok"
    assert {v["outcome"] for v in last["vehicles"]} == {"landed"}

    described = service.request("GET", f"/api/runs/{run_id}").body
    assert described["status"] == "ok" and described["ok"] and described["reasons"] == []
    assert described["metrics"]["formation"]["converged"]
    assert {"metrics.json", "vehicle-1.tlog", "epochs.jsonl", "service.json"} <= set(described["files"])
    assert service.request("GET", f"/api/runs/{run_id}/files/metrics.json").body == described["metrics"]
    assert service.request("GET", f"/api/runs/{run_id}/files/..%2Fservice.json").status == 404
    listed = service.request("GET", "/api/runs").body
    assert listed["flying"] is None and run_id in [r["id"] for r in listed["runs"]]
    replay = service.request("GET", f"/api/runs/{run_id}/replay").body
    assert set(replay["vehicles"]) == {str(s) for s in SYSIDS}
    assert max(p[2] for p in replay["vehicles"]["2"]["pos_m"]) > 2.5
    assert service.request("POST", f"/api/runs/{run_id}/abort").status == 409


def test_abort_lands_the_swarm_now(service: Service) -> None:
    started = service.request("POST", "/api/runs", {"name": SHORT})
    assert started.status == 201, started.text
    run_id = started.body["id"]
    aborted_at = None
    last: dict = {}
    for message in service.frames(run_id):
        if message["type"] != "frame":
            continue
        last = message
        airborne = len(message["vehicles"]) == 4 and min(v["pos_m"][2] for v in message["vehicles"]) > 1.0
        if aborted_at is None and airborne:
            answer = service.request("POST", f"/api/runs/{run_id}/abort")
            assert answer.status == 202 and answer.body["status"] == "aborting"
            aborted_at = message["t_s"]
    assert aborted_at is not None, "the swarm never got airborne"
    assert last["status"] == "aborted"
    assert all(v["pos_m"][2] < 0.3 and not v["armed"] for v in last["vehicles"]), last["vehicles"]
    described = service.request("GET", f"/api/runs/{run_id}").body
    assert described["status"] == "aborted"
    # Landed there and then: the leader never reached the goal 3 m north, where the full run ends.
    assert described["metrics"]["goal"]["error_m"] > 0.5
