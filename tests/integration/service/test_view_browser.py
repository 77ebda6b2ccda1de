"""The live view in a real headless Chromium (Debian's ``chromium`` and ``chromium-driver``, driven by
Selenium): during an obstacle run (paper scenario 3 case 2, the line through the gap) every vehicle
appears and moves and the switch event shows; the same page replays the run from its directory.

Screenshots go to ``$SWARM_GCS_SCREENSHOTS`` (default: the test's temporary folder). Skipped, with
the reason, when the browser or its driver is not installed (``.ci/run`` installs both).
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import yaml

from tests.integration.service.conftest import REPO_MISSIONS, Service

pytestmark = [pytest.mark.integration, pytest.mark.browser]

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
GAP = REPO_MISSIONS / "paper-s3-case2-gap.yaml"
SYSIDS = {"1", "2", "3", "4"}


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if CHROMIUM is None or DRIVER is None:
        pytest.skip("headless Chromium is not installed (apt-get install chromium chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service as DriverService

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,900"):
        options.add_argument(argument)
    driver = webdriver.Chrome(options=options, service=DriverService(DRIVER))
    yield driver
    driver.quit()


@pytest.fixture
def screenshots(tmp_path: Path) -> Path:
    folder = Path(os.environ.get("SWARM_GCS_SCREENSHOTS", tmp_path))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _wait(what: str, ready: Callable[[], object], timeout_s: float) -> object:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = ready()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"the view never showed {what} within {timeout_s:g} s")


def _gap_run(service: Service) -> str:
    document = yaml.safe_load(GAP.read_text())
    document["outputs"] = {"plots": False}  # the figures are not what this test looks at
    started = service.request("POST", "/api/runs", {"yaml": yaml.safe_dump(document), "file_name": GAP.name})
    assert started.status == 201, started.text
    return started.body["id"]


def test_live_view_shows_the_swarm_move_and_switch_then_replays_it(
    service: Service, browser: object, screenshots: Path
) -> None:
    driver = browser
    run_id = _gap_run(service)
    driver.get(f"{service.url}/?run={run_id}")

    def state() -> dict:
        return driver.execute_script("return window.viewState")  # type: ignore[attr-defined]

    _wait("every vehicle", lambda: set(state()["vehicles"]) == SYSIDS, 60)
    switched = _wait(
        "a switch event",
        lambda: [e for e in state()["events"] if e["kind"] == "switch"],
        120,
    )
    assert "line" in switched[0]["text"]

    def moved_south() -> bool:  # every vehicle flew at least 15 m towards and into the gap
        seen = state()
        return all(seen["first"][s][1] - seen["vehicles"][s][1] > 15.0 for s in SYSIDS)

    _wait("every vehicle move 15 m south", moved_south, 120)
    driver.save_screenshot(str(screenshots / "live-switch.png"))  # type: ignore[attr-defined]
    _wait("the end of the run", lambda: state()["phase"] == "done", 180)
    stats = driver.execute_script("return window.viewStats")  # type: ignore[attr-defined]
    assert stats["fps"] >= 10 or stats["frames"] > 200, stats
    assert stats["lag_ms_p95"] < 250, stats
    assert state()["status"] == "ok"
    driver.save_screenshot(str(screenshots / "live-end.png"))  # type: ignore[attr-defined]

    driver.get(f"{service.url}/?replay={run_id}")
    _wait("the replay's vehicles", lambda: set(state()["vehicles"]) == SYSIDS, 30)
    driver.execute_script("document.getElementById('speed').value = '10'")  # type: ignore[attr-defined]
    _wait("the replay's switch", lambda: [e for e in state()["events"] if e["kind"] == "switch"], 60)
    driver.save_screenshot(str(screenshots / "replay-switch.png"))  # type: ignore[attr-defined]
    _wait("the replay's end", lambda: state()["phase"] == "done", 60)
    replayed = state()
    assert all(replayed["vehicles"][s][2] < 0.3 for s in SYSIDS)  # landed at the end
    assert len([e for e in replayed["events"] if e["kind"] == "switch"]) == 2  # to the line and back
