"""Run directories checked and claimed before take-off, and result files written whole or not at all
(gcs.run.run_directory, gcs.results.files, gcs.results.logs)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.results.files import RESULTS_INCOMPLETE_STATUS, ResultWriteError, write_text_atomic
from gcs.results.logs import TlogWriter
from gcs.run.run_directory import (
    RESULTS_ALLOWANCE_BYTES,
    prepare_run_directory,
    required_bytes,
    run_files_in,
)
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mission import Mission, load_mission
from tests.support.filesystems import fill, read_only, small_tmpfs

MISSION_PATH = Path(__file__).parents[2] / "integration" / "service" / "missions" / "short-diamond.yaml"
DURATION_S = 72.0  # the mission's 40 s limit and 32 s of preflight


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load_mission(MISSION_PATH)


def _prepare(directory: Path, mission: Mission) -> Path:
    return prepare_run_directory(directory, MISSION_PATH, mission, DURATION_S)


def _snapshot(directory: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in directory.iterdir()}


def test_a_new_directory_is_created_and_claimed_with_the_mission(tmp_path: Path, mission: Mission) -> None:
    run_dir = _prepare(tmp_path / "runs" / "s1", mission)
    assert (run_dir / "mission.yaml").read_bytes() == MISSION_PATH.read_bytes()
    assert run_files_in(run_dir) == ["mission.yaml"]


def test_an_empty_directory_or_one_of_other_files_is_used_and_nothing_in_it_touched(
    tmp_path: Path, mission: Mission
) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    before = _snapshot(tmp_path)
    _prepare(tmp_path, mission)
    after = _snapshot(tmp_path)
    assert after.pop("mission.yaml")[0] == MISSION_PATH.read_bytes()
    assert after == before


@pytest.mark.parametrize("left", ["vehicle-3.tlog", "metrics.json", "mission.yaml", "sitl.log"])
def test_a_directory_that_holds_a_run_is_refused_naming_it_and_nothing_changes(
    tmp_path: Path, mission: Mission, left: str
) -> None:
    (tmp_path / left).write_bytes(b"the first run's")
    before = _snapshot(tmp_path)
    with pytest.raises(UserError, match=rf"run directory {tmp_path} holds a run already \({left}\): "):
        _prepare(tmp_path, mission)
    assert _snapshot(tmp_path) == before


def test_the_same_directory_twice_is_refused_the_second_time(tmp_path: Path, mission: Mission) -> None:
    _prepare(tmp_path / "run", mission)
    with pytest.raises(
        UserError, match=r"holds a run already \(mission\.yaml\): give another directory \(--out\)"
    ):
        _prepare(tmp_path / "run", mission)


def test_a_file_where_the_directory_should_be_is_refused(tmp_path: Path, mission: Mission) -> None:
    (tmp_path / "run").write_text("not a directory")
    with pytest.raises(UserError, match=r"run directory .*/run is not a directory"):
        _prepare(tmp_path / "run", mission)
    with pytest.raises(UserError, match=r"run directory .*/run/inner cannot be created \(Not a directory\)"):
        _prepare(tmp_path / "run" / "inner", mission)


def test_a_read_only_directory_is_refused_before_take_off(tmp_path: Path, mission: Mission) -> None:
    directory = tmp_path / "ro"
    directory.mkdir()
    with read_only(directory):
        with pytest.raises(
            UserError,
            match=r"run directory .*/ro is not writable \((Read-only file system|Permission denied)\)",
        ):
            _prepare(directory, mission)
        assert not list(directory.iterdir())


def test_a_disk_without_room_for_the_run_is_refused_with_the_need(tmp_path: Path, mission: Mission) -> None:
    need = required_bytes(mission, DURATION_S)
    with small_tmpfs(tmp_path / "disk", need // 2) as disk:
        with pytest.raises(UserError, match=r"has [\d.]+ MB free, and this run needs at least 12\.0 MB"):
            _prepare(disk / "run", mission)
        assert run_files_in(disk / "run") == []
    with small_tmpfs(tmp_path / "disk", need + 2**20) as disk:
        _prepare(disk / "run", mission)


def test_the_room_needed_is_every_vehicle_s_telemetry_for_the_duration_and_the_allowance(
    mission: Mission,
) -> None:
    per_second = required_bytes(mission, 2.0) - required_bytes(mission, 1.0)
    assert required_bytes(mission, 0.0) == RESULTS_ALLOWANCE_BYTES
    # Four vehicles at the default rates: 12.6 kB/s each (9.6 of telemetry, 3.0 of the GCS's
    # setpoints and heartbeats), above the 10.9 kB/s a lockstep S1 logged.
    assert per_second == pytest.approx(4 * 12_599, rel=0.01)
    one_vehicle = mission.model_copy(update={"vehicles": mission.vehicles[:1]})
    assert required_bytes(one_vehicle, 2.0) - required_bytes(one_vehicle, 1.0) == pytest.approx(
        per_second / 4
    )


def test_an_atomic_write_that_fails_keeps_the_previous_file_and_leaves_nothing(tmp_path: Path) -> None:
    with small_tmpfs(tmp_path / "disk", 256 * 1024) as disk:
        target = write_text_atomic(disk / "metrics.json", '{"old": true}\n')
        fill(disk)
        with pytest.raises(
            ResultWriteError, match=r"could not write .*/metrics\.json: No space left on device"
        ) as error:
            write_text_atomic(target, "x" * 100_000)
        assert error.value.exit_status == RESULTS_INCOMPLETE_STATUS
        assert target.read_text() == '{"old": true}\n'
        assert sorted(p.name for p in disk.iterdir()) == ["ballast", "ballast-tail", "metrics.json"]


def test_an_atomic_write_into_a_read_only_directory_is_one_error(tmp_path: Path) -> None:
    with read_only(tmp_path), pytest.raises(ResultWriteError, match=r"could not write .*/run\.json: "):
        write_text_atomic(tmp_path / "run.json", "{}")


def test_a_tlog_on_a_full_disk_stops_says_why_and_keeps_what_it_wrote(tmp_path: Path) -> None:
    message = mavlink.MAVLink_heartbeat_message(2, 3, 0, 4, 4, 3)
    frame = message.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
    with small_tmpfs(tmp_path / "disk", 128 * 1024) as disk:
        writer = TlogWriter(disk / "vehicle-1.tlog", clock_us=lambda: 1_000_000)
        for _ in range(100):
            writer.write_frame(1_000_000, frame)
        writer.flush()
        fill(disk)
        for _ in range(10_000):  # more than the write buffer: the writes reach the full disk
            writer.write_frame(2_000_000, frame)
        writer.close()  # never raises: a vehicle in flight must not lose its agent to the disk
        assert writer.error is not None and "No space left on device" in writer.error
        assert writer.count < 10_100
        log = mavutil.mavlink_connection(str(disk / "vehicle-1.tlog"))
        kept = sum(1 for _ in iter(lambda: log.recv_match(type="HEARTBEAT"), None))
        log.close()
        assert 100 <= kept <= writer.count  # the records the disk took, in order; the buffer's rest is lost
