"""The live view's figures, run by hand (minutes, both cores; not collected by pytest):

    python tests/integration/service/bench_view.py --vehicles 16 128

For each grid of N vehicles (``benchmarks/mission_speed.py``'s: 4 nearest neighbours, 3 m up, 5 m
north, lockstep) it flies the mission twice: with ``swarm-gcs run`` (the engine alone), and through
``swarm-gcs serve`` with the live view open in headless Chromium. It prints, over the flight (take-off
to landing), the view's draw rate, its lag (the service's sampling to the frame drawn in the
browser, same machine clock: mean, worst 95th percentile of the rolling 200-frame window, max),
the mean age of the stalest vehicle's newest state at sampling, the live feed's own CPU per frame
(``sample_cpu_ms`` of its frames: sampling, encoding, handing over), and the CPU the service adds
per vehicle: CPU seconds of the service process and its children (the SITL) minus those of the CLI
run and its children for the same mission, divided by vehicles and by the simulated flight; and the
host's load average over the flight (the cores are shared: the figures mean little without it).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))

from tests.integration.service.conftest import Service, start_service, stop_service  # noqa: E402


def grid_mission(count: int) -> dict:
    """The grid of ``benchmarks/mission_speed.py`` (loaded from its file: benchmarks is no package)."""
    spec = importlib.util.spec_from_file_location("mission_speed", ROOT / "benchmarks" / "mission_speed.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["mission_speed"] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module.grid_mission(count)


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _process_cpu_s(pid: int) -> float:
    """utime + stime + reaped children's (cutime + cstime) of a process, seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return sum(int(f) for f in fields[11:15]) / os.sysconf("SC_CLK_TCK")


def cli_cpu_s(mission: Path, out: Path) -> float | None:
    """CPU seconds of ``swarm-gcs run`` and its children for the mission; None when it failed (a
    loaded host can stretch 128 vehicles' preflight past its timeout)."""
    before = _children_cpu_s()
    done = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "run", str(mission), "--out", str(out)],
        check=False,
        capture_output=True,
        text=True,
    )
    if done.returncode:
        print(
            f"swarm-gcs run {mission.name} failed: {done.stdout.strip()} {done.stderr.strip()[:300]}",
            flush=True,
        )
        return None
    return _children_cpu_s() - before


def served(service: Service, mission: Path, driver: object) -> tuple[float, dict, list[dict]]:
    before = _process_cpu_s(service.process.pid)
    started = service.request("POST", "/api/runs", {"yaml": mission.read_text(), "file_name": mission.name})
    assert started.status == 201, started.text
    run_id = started.body["id"]
    driver.get(f"{service.url}/?run={run_id}")  # type: ignore[attr-defined]
    samples = []
    while True:
        time.sleep(1.0)
        state = driver.execute_script("return [window.viewState.phase, window.viewStats]")  # type: ignore[attr-defined]
        if state[0] in ("takeoff", "cruise"):
            samples.append(state[1] | {"load": os.getloadavg()[0]})
        if state[0] == "done":
            break
    described = service.request("GET", f"/api/runs/{run_id}").body
    return _process_cpu_s(service.process.pid) - before, described, samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, nargs="+", default=[16, 128])
    parser.add_argument(
        "--no-alone",
        dest="alone",
        action="store_false",
        help="skip the swarm-gcs run baseline (no CPU-per-vehicle figure; half the time)",
    )
    args = parser.parse_args()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service as DriverService

    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,900"):
        options.add_argument(argument)
    driver = webdriver.Chrome(options=options, service=DriverService("/usr/bin/chromedriver"))
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        service = start_service(root / "runs", root)
        try:
            for count in args.vehicles:
                mission = root / f"grid-{count}.yaml"
                mission.write_text(yaml.safe_dump(grid_mission(count)))
                alone = cli_cpu_s(mission, root / f"cli-{count}") if args.alone else None
                cpu, described, samples = served(service, mission, driver)
                if not samples:
                    print(
                        f"{count} vehicles: the served run flew no frame: {described.get('reasons')}",
                        flush=True,
                    )
                    continue
                metrics = root / f"cli-{count}" if alone is not None else root / "runs" / described["id"]
                flight_s = json.loads((metrics / "metrics.json").read_text())["duration_s"]
                fps = sorted(s["fps"] for s in samples)
                lag_mean = sum(s["lag_ms_mean"] for s in samples) / len(samples)
                lag_p95 = max(s["lag_ms_p95"] for s in samples)
                lag_max = max(s["lag_ms_max"] for s in samples)
                draw = max(s["render_ms_mean"] for s in samples)
                age = sum(s["state_age_ms_mean"] for s in samples) / len(samples)
                sample_ms = sum(s["sample_cpu_ms_mean"] or 0 for s in samples) / len(samples)
                loads = sorted(s["load"] for s in samples)
                added = "" if alone is None else f"+{(cpu - alone) / count / flight_s * 1e3:.2f} ms "
                print(
                    f"{count} vehicles: run {described['status']}, view {fps[len(fps) // 2]:.1f} Hz median "
                    f"(min {fps[0]:.1f}) over {len(samples)} s of flight; lag mean {lag_mean:.0f} ms, "
                    f"p95 worst {lag_p95:.0f} ms, max {lag_max:.0f} ms; draw {draw:.1f} ms/frame; stalest "
                    f"state at sampling {age:.0f} ms; CPU alone {alone or math.nan:.1f} s, "
                    f"served {cpu:.1f} s: {added or '(no CLI run) '}CPU per vehicle per simulated second "
                    f"({flight_s:.0f} s simulated); "
                    f"the feed's own CPU {sample_ms:.2f} ms a frame = {sample_ms / count * 1e3:.1f} us "
                    f"per vehicle per frame; host load {loads[0]:.1f}-{loads[-1]:.1f} "
                    f"(median {loads[len(loads) // 2]:.1f})",
                    flush=True,
                )
        finally:
            stop_service(service)
            driver.quit()


if __name__ == "__main__":
    main()
