"""Result files that cannot be written during a run: the run says so in one line, exits 3 (its
results are incomplete), and keeps every tlog written so far.

Real flights (built-in SITL subprocess, pymavlink links, zenoh): a disk that fills in flight (a
real tmpfs filled by another writer; skipped where this process cannot mount), where the swarm
flies on and lands and only the final results are lost; and a result file the supervisor cannot
write while it flies, where it lands the swarm, since the run can no longer be recorded.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from gcs.cli.main import main
from gcs.results.files import RESULTS_INCOMPLETE_STATUS
from gcs.results.telemetry import read_tlog
from gcs.run.run_directory import required_bytes
from protocols.mission import load_mission
from tests.support.filesystems import fill, small_tmpfs

pytestmark = pytest.mark.integration

MISSION = Path(__file__).parents[1] / "service" / "missions" / "short-diamond.yaml"
FILL_AFTER_BYTES = 60_000  # of the leader's tlog: about 6 s of telemetry, in the climb


def _fill_once_flying(disk: Path, leader_log: Path, filled: list[int], deadline_s: float) -> None:
    """Another writer: once the flight has logged a few seconds, fill the disk up."""
    while time.monotonic() < deadline_s:
        if leader_log.exists() and leader_log.stat().st_size >= FILL_AFTER_BYTES:
            filled.append(fill(disk))
            return
        time.sleep(0.02)  # polling another process's file: there is nothing to wait on


def test_a_disk_full_in_flight_keeps_the_tlogs_lands_the_swarm_and_says_the_results_are_incomplete(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = load_mission(MISSION)
    need = required_bytes(mission, mission.timing.time_limit_s + 40.0)
    filled: list[int] = []
    with small_tmpfs(tmp_path / "disk", need + 2**20) as disk:
        out = disk / "run"
        filler = threading.Thread(
            target=_fill_once_flying, args=(disk, out / "vehicle-1.tlog", filled, time.monotonic() + 120)
        )
        filler.start()
        try:
            status = main(["run", str(MISSION), "--out", str(out)])
        finally:
            filler.join()
        err = capsys.readouterr().err
        assert filled and filled[0] > 0, "the disk was never filled"
        assert status == RESULTS_INCOMPLETE_STATUS, err
        assert "No space left on device" in err
        assert f"the results in {out} are incomplete" in err
        assert "Traceback" not in err
        # The flight itself went on to its landing: no other reason than the unwritten files.
        lines = [line for line in err.splitlines() if line.startswith("swarm-gcs run: ")]
        assert lines and all("incomplete" in line for line in lines), err
        # Every vehicle's log is kept and readable up to about where the disk filled: cut, not lost.
        for sysid in mission.system_ids():
            tlog = read_tlog(out / f"vehicle-{sysid}.tlog")
            assert tlog.t_s.size > 0, sysid
        assert not list(out.glob(".*.tmp")), "a temporary result file was left behind"
        assert (out / "mission.yaml").read_bytes() == MISSION.read_bytes()


def test_a_result_that_cannot_be_written_in_flight_lands_the_swarm_and_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``epochs.jsonl`` made unwritable (a directory in its place, by another hand, as soon as the
    run has claimed its directory): the supervisor cannot record the flight, so it lands the swarm."""
    out = tmp_path / "run"

    def take_the_epochs_name() -> None:
        deadline = time.monotonic() + 60
        while not (out / "mission.yaml").exists() and time.monotonic() < deadline:
            time.sleep(0.001)  # polling another writer's directory: there is nothing to wait on
        (out / "epochs.jsonl").mkdir()

    saboteur = threading.Thread(target=take_the_epochs_name)
    saboteur.start()
    try:
        status = main(["run", str(MISSION), "--out", str(out)])
    finally:
        saboteur.join()
    err = capsys.readouterr().err
    assert status == RESULTS_INCOMPLETE_STATUS, err
    assert f"could not write {out / 'epochs.jsonl'}: Is a directory. The swarm was told to land." in err
    assert "Traceback" not in err
    assert sorted(p.name for p in out.glob("vehicle-*.tlog")) == [f"vehicle-{i}.tlog" for i in (1, 2, 3, 4)]
