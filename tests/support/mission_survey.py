"""Fly many generated missions by hand and classify what fails (issue 11's failure classes).

``python -m tests.support.mission_survey 0:200`` draws each seed's mission
(:mod:`tests.support.mission_generator`), checks it as ``swarm-gcs check`` does, and flies every
accepted one in process (:mod:`tests.support.inprocess_flight`); ``--real`` flies the accepted ones
with ``swarm-gcs run`` instead (the SITL process, sockets, zenoh: slower, and it also shows
deadlocks and start failures). One line per seed: its class, the seed, the mission and a one-line
cause; then a count per class. ``--out DIR`` keeps the mission files (and the real runs).

Classes: ``ok`` (flew within its limits), ``refused`` (a bad mission check refused: right),
``refused: take-off`` and ``refused: unstable`` (a mission drawn to fly whose starts or graph check
refuses, with the reason: fair),
``check accepts bad mission``, ``check refuses a good one`` (the planner found no path where a
user would expect one), ``plan`` (the plan itself breaks its margin or separation), and from the
verdict ``collision``, ``clearance``, ``separation``, ``goal``, ``formation`` (never converged or
beyond its bound); ``run`` (``swarm-gcs run`` failed otherwise, e.g. neighbours missing: a
deadlock), ``traceback`` (anything raised that is not a user error), ``slow check`` is added when
check took longer than :data:`SLOW_CHECK_S` (with ``--check-limit-s``, default 60, a check still
planning then is stopped and the seed not flown).
"""

from __future__ import annotations

import argparse
import collections
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

from tests.support.inprocess_flight import check_mission, fly_in_process
from tests.support.mission_generator import GeneratedMission, generate_mission

SLOW_CHECK_S = 10.0
VERDICT_CLASSES = ("collision", "clearance", "separation", "goal", "formation")


def plan_problems(checked) -> list[str]:
    """The plan's own breaches of the mission's margin and separation (empty without a plan)."""
    plan, mission = checked.plan, checked.mission
    if plan is None:
        return []
    problems = []
    if plan.min_clearance_m < mission.safety.obstacle_margin_m:
        problems.append(
            f"planned clearance {plan.min_clearance_m:.2f} m < margin {mission.safety.obstacle_margin_m} m"
        )
    if plan.min_separation_m < mission.safety.min_separation_m:
        problems.append(
            f"planned separation {plan.min_separation_m:.2f} m < minimum {mission.safety.min_separation_m} m"
        )
    return problems


def _refusal_class(refusal: str) -> str:
    """What refused a mission drawn to fly: its take-off or its graph's stability (the user's
    starts or gains, so a fair refusal), or the planner (a way a user would expect)."""
    if "take-off:" in refusal:
        return "refused: take-off"
    if "unstable" in refusal:
        return "refused: unstable"
    return "check refuses a good one"


def _classes(reasons: list[str]) -> list[str]:
    found = [c for c in VERDICT_CLASSES if any(r.startswith(f"{c}:") for r in reasons)]
    return found or (["run"] if reasons else ["ok"])


def _fly_real(path: Path, out: Path) -> tuple[int, list[str]]:
    """``swarm-gcs run`` on the file: its exit status and the lines it printed about the outcome."""
    done = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "run", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    lines = [line.strip() for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    return done.returncode, lines[-6:]


class _CheckTimeoutError(Exception):
    """``check`` took longer than the survey's limit."""


def _timed_out(_signum: int, _frame: object) -> None:
    raise _CheckTimeoutError


def survey(
    generated: GeneratedMission, directory: Path, real: bool, check_limit_s: int = 0
) -> tuple[list[str], str]:
    """The classes of one seed's outcome and a one-line cause (``check`` stopped after
    ``check_limit_s`` seconds when positive: class ``slow check``, not flown)."""
    path = generated.write(directory)
    started = time.monotonic()
    previous = signal.signal(signal.SIGALRM, _timed_out)
    signal.alarm(check_limit_s)
    try:
        checked = check_mission(path)
    except _CheckTimeoutError:
        return ["slow check"], f"check still planning after {check_limit_s} s: stopped"
    except Exception as error:
        return ["traceback"], f"check raised {traceback.format_exception_only(error)[-1].strip()}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    slow = ["slow check"] if time.monotonic() - started > SLOW_CHECK_S else []
    took = f"check {time.monotonic() - started:.1f} s"
    if checked.refusal is not None:
        last = checked.refusal.splitlines()[-1].strip()
        if generated.defect is not None:
            return ["refused", *slow], f"{took}; {last}"
        return [_refusal_class(checked.refusal), *slow], f"{took}; {last}"
    classes = ["check accepts bad mission"] if generated.defect is not None else []
    problems = plan_problems(checked)
    if problems:
        classes.append("plan")
    try:
        if real:
            status, lines = _fly_real(path, directory / generated.name)
            flown = [] if status == 0 else lines
            classes += _classes([line for line in flown if ":" in line]) if status else ["ok"]
            return classes + slow, f"{took}; run exit {status}; " + " | ".join(flown)[:400]
        run = fly_in_process(checked.mission, checked.plan)
    except Exception as error:
        return [*classes, "traceback"], f"{took}; {traceback.format_exception_only(error)[-1].strip()}"
    classes += _classes(run.reasons)
    cause = "; ".join([*problems, *run.reasons])[:400] or "kept every limit"
    return classes + slow, f"{took}; flew {run.flown_s:.0f} s in {run.wall_s:.1f} s wall; {cause}"


def _seeds(spec: str) -> range:
    first, _, last = spec.partition(":")
    return range(int(first), int(last)) if last else range(int(first), int(first) + 1)


def main(argv: list[str] | None = None) -> int:
    """Survey the seeds given as ``FIRST:END`` ranges or single seeds (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seeds", nargs="+", help="seeds: N or FIRST:END (END excluded)")
    parser.add_argument("--real", action="store_true", help="fly with swarm-gcs run instead of in process")
    parser.add_argument("--out", type=Path, help="keep the mission files (and real runs) here")
    parser.add_argument(
        "--check-limit-s", type=int, default=60, help="stop a check after this long (0: never)"
    )
    args = parser.parse_args(argv)
    directory = args.out or Path(tempfile.mkdtemp(prefix="mission-survey-"))
    directory.mkdir(parents=True, exist_ok=True)
    counts: collections.Counter[str] = collections.Counter()
    for spec in args.seeds:
        for seed in _seeds(spec):
            generated = generate_mission(seed)
            classes, cause = survey(generated, directory, args.real, args.check_limit_s)
            counts.update(classes)
            print(f"{','.join(classes):28s} {generated.summary} :: {cause}", flush=True)
    print("counts: " + ", ".join(f"{name} {n}" for name, n in counts.most_common()))
    print(f"missions in {directory}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
