"""The soak's own checks (benchmarks/soak.py), which the hour-long run by hand relies on: the tlog
continuity check finds lost, duplicated and late frames and reads what pymavlink reads; the fault
plan silences only vehicles nobody flies behind, the predicted leader for a leader fault, and keeps
a majority. Milliseconds; the soak itself is never run here."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks.soak import LEGS, at_rear, check_tlog, soak_mission
from gcs.results.logs import TlogWriter
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_framing import Framer

STEP_US = 20_000


def _position(t_ms: int) -> mavlink.MAVLink_local_position_ned_message:
    return mavlink.MAVLink_local_position_ned_message(t_ms, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0)


def _tlog(path: Path, dropped: set[int], repeated: set[int], count: int = 300) -> None:
    """``count`` LOCAL_POSITION_NED frames of vehicle 7 at 50 Hz and a heartbeat a second; frames
    ``dropped`` are framed (their sequence numbers used) but not logged, ``repeated`` logged twice."""
    framer = Framer(7, 1)
    with TlogWriter(path) as writer:
        for k in range(count):
            t_us = 1_000_000 + k * STEP_US
            frame = framer.frame(_position(t_us // 1000))
            if k not in dropped:
                writer.write_frame(t_us, frame)
            if k in repeated:
                writer.write_frame(t_us, frame)
            if k % 50 == 0:
                writer.write_frame(t_us, framer.frame(mavlink.MAVLink_heartbeat_message(2, 3, 0, 4, 4, 3)))


def _pymavlink_count(path: Path) -> int:
    log = mavutil.mavlink_connection(str(path))
    count = 0
    while (msg := log.recv_msg()) is not None:
        count += msg.get_type() != "BAD_DATA"
    log.close()
    return count


def test_a_whole_log_has_no_gap(tmp_path: Path) -> None:
    path = tmp_path / "vehicle-7.tlog"
    _tlog(path, set(), set())
    report = check_tlog(path)
    assert report["records"] == _pymavlink_count(path) == 306
    assert report["unaccounted_bytes"] == 0
    assert (report["lost"], report["duplicated"], report["position_gaps"]) == (0, 0, 0)
    assert report["max_position_interval_s"] == pytest.approx(0.02)
    assert report["senders"] == ["7:1"]


def test_lost_duplicated_and_late_frames_are_counted(tmp_path: Path) -> None:
    path = tmp_path / "vehicle-7.tlog"
    _tlog(path, dropped={10, 120, 121, 122}, repeated={200})
    report = check_tlog(path)
    assert report["records"] == _pymavlink_count(path)
    assert report["lost"] == 4
    assert report["duplicated"] == 1
    assert report["position_gaps"] == 1  # 120..122 missing: 80 ms without a position, over 60 ms
    assert report["max_position_interval_s"] == pytest.approx(0.08)
    assert report["position_backwards"] == 1  # the repeated frame's interval is zero


def test_damaged_bytes_are_unaccounted(tmp_path: Path) -> None:
    path = tmp_path / "vehicle-7.tlog"
    _tlog(path, set(), set(), count=20)
    data = bytearray(path.read_bytes())
    data[8 + 10 + 2] ^= 0xFF  # in the first position frame's payload: its checksum fails
    path.write_bytes(bytes(data))
    assert check_tlog(path)["unaccounted_bytes"] > 0


def test_a_vehicle_is_at_the_rear_only_with_nobody_behind_it_in_its_lane() -> None:
    everyone = set(range(1, 17))
    assert at_rear(13, everyone, "north")  # the south-west corner, flying north
    assert not at_rear(1, everyone, "north")  # 5, 9 and 13 fly behind the leader
    assert at_rear(1, everyone, "south")
    assert at_rear(5, everyone - {1}, "west") and not at_rear(6, everyone, "west")


@pytest.mark.parametrize("kill_agents", [True, False])
def test_the_plan_silences_only_rear_vehicles_and_keeps_a_majority(kill_agents: bool) -> None:
    document, faults = soak_mission(3600.0, 240.0, kill_agents, seed=1)
    assert len(faults) >= 12
    kinds = {f.kind for f in faults}
    assert {"follower", "leader", "two_followers", "gust"} <= kinds
    assert ("agent_kill" in kinds) == kill_agents
    alive = set(range(1, 17))
    for fault in faults:
        assert all(at_rear(s, alive, fault.leg) for s in fault.vehicles), fault
        assert fault.leg in LEGS or not fault.vehicles
        if fault.kind == "leader":
            assert fault.vehicles == [fault.leader_before]
        assert len(alive) - len(fault.vehicles) > len(alive) / 2
        alive -= set(fault.vehicles)
    silenced = {f["vehicle"] for f in document["faults"]}
    planned = {f"V{s}" for f in faults if f.kind != "agent_kill" for s in f.vehicles}
    assert silenced == planned
    assert len(document["wind"]["gusts"]) == sum(f.kind.endswith("gust") for f in faults)
