"""The ArduPilot SITL harness itself (tests/support/ardupilot.py): boot, placement, clocks, shutdown.

These need no GCS: pymavlink watches each vehicle on its monitor port (SERIAL1) until it is ready
to arm. Wall times are printed (``pytest -s``), never asserted: the machine is shared; the
figures are benchmarks/ardupilot_boot.py's.
"""

from __future__ import annotations

import itertools
import os
import time
from pathlib import Path

import pytest

from protocols.mavlink_dialect import mavlink, mavutil
from tests.support.ardupilot import (
    ARDUCOPTER_ENV,
    DEFAULT_ORIGIN,
    InstanceSpec,
    enu_error_m,
    instance_free,
    load_document,
    missing_reason,
    specs_from_mission,
)

pytestmark = [pytest.mark.integration, pytest.mark.ardupilot]

REPO_ROOT = Path(__file__).resolve().parents[3]
S1_MISSION = REPO_ROOT / "missions" / "paper-s1-diamond.yaml"
READY_TIMEOUT_S = 150.0  # about 45 s each on an idle machine; four at once on two shared cores take longer
STAGGER_S = 5.0


def _param(connection: str, sysid: int, name: str, timeout_s: float = 10.0) -> float:
    link = mavutil.mavlink_connection(connection, source_system=254, source_component=192)
    try:
        deadline = time.monotonic() + timeout_s
        link.mav.param_request_read_send(sysid, 1, name.encode(), -1)
        while time.monotonic() < deadline:
            message = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if message is not None and message.param_id == name:
                return float(message.param_value)
            link.mav.param_request_read_send(sysid, 1, name.encode(), -1)
        raise TimeoutError(f"no PARAM_VALUE {name} from sysid {sysid} within {timeout_s} s")
    finally:
        link.close()


def _boot_clock_offsets_ms(connections: dict[int, str], timeout_s: float = 10.0) -> dict[int, float]:
    """Each vehicle's ``time_boot_ms`` minus this process's monotonic clock (ms), from SYSTEM_TIME."""
    offsets = {}
    for sysid, connection in connections.items():
        link = mavutil.mavlink_connection(connection, source_system=254, source_component=193)
        try:
            link.mav.command_long_send(
                sysid,
                1,
                mavlink.MAV_CMD_REQUEST_MESSAGE,
                0,
                mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
                0,
                0,
                0,
                0,
                0,
                0,
            )
            message = link.recv_match(type="SYSTEM_TIME", blocking=True, timeout=timeout_s)
            assert message is not None, f"no SYSTEM_TIME from sysid {sysid}"
            offsets[sysid] = message.time_boot_ms - time.monotonic() * 1000.0
        finally:
            link.close()
    return offsets


def test_a_missing_binary_skips_naming_the_path_and_the_variable(tmp_path, monkeypatch):
    absent = tmp_path / "nowhere" / "arducopter"
    monkeypatch.setenv(ARDUCOPTER_ENV, str(absent))
    reason = missing_reason()
    assert reason is not None and str(absent) in reason and ARDUCOPTER_ENV in reason

    not_executable = tmp_path / "arducopter"
    not_executable.write_text("")
    monkeypatch.setenv(ARDUCOPTER_ENV, str(not_executable))
    reason = missing_reason()
    assert reason is not None and "not executable" in reason and ARDUCOPTER_ENV in reason


def test_one_instance_becomes_ready_with_its_parameters_and_stops_clean(ardupilot_swarm):
    swarm = ardupilot_swarm([InstanceSpec(7, "solo", (0.0, 0.0, 0.0), params={"GUID_OPTIONS": 8})])
    (vehicle,) = swarm.instances
    assert vehicle.connection == f"tcp:127.0.0.1:{5760 + 10 * vehicle.instance}"
    assert vehicle.monitor_port == vehicle.port + 2

    ready = swarm.wait_ready(READY_TIMEOUT_S)[7]
    print(f"\none ArduCopter: ready {ready.wall_s:.1f} s after boot (time_boot_ms {ready.time_boot_ms})")
    assert ready.sysid == 7
    assert ready.position_error_m <= 0.5
    assert enu_error_m(DEFAULT_ORIGIN, ready.origin, (0.0, 0.0, 0.0)) <= 0.5  # the EKF origin is its home
    assert _param(vehicle.monitor_connection, 7, "GUID_OPTIONS") == 8  # the generated .parm is layered
    assert _param(vehicle.monitor_connection, 7, "MAV_SYSID") == 7

    swarm.stop()
    with pytest.raises(ProcessLookupError):
        os.killpg(vehicle.pid, 0)  # the whole process group is gone
    assert not vehicle.workdir.exists()
    assert instance_free(vehicle.instance)


def test_four_instances_in_parallel_stand_at_their_mission_starts_on_their_own_clocks(ardupilot_swarm):
    specs = specs_from_mission(load_document(S1_MISSION))
    swarm = ardupilot_swarm(specs, stagger_s=STAGGER_S)
    assert len({vehicle.instance for vehicle in swarm.instances}) == 4
    assert len({vehicle.port for vehicle in swarm.instances}) == 4

    readiness = swarm.wait_ready(READY_TIMEOUT_S)
    print("\nfour ArduCopters booted 5 s apart, ready after boot: " + ", ".join(
        f"sysid {sysid} {ready.wall_s:.1f} s" for sysid, ready in sorted(readiness.items())
    ))  # fmt: skip
    for spec in specs:
        ready = readiness[spec.sysid]
        assert ready.sysid == spec.sysid
        # GLOBAL_POSITION_INT, in the mission frame, is the vehicle's initial_position_m
        assert enu_error_m(DEFAULT_ORIGIN, ready.position, spec.position_enu_m) <= 0.5, spec
        # and its EKF origin is its own home, not the mission's origin
        assert enu_error_m(DEFAULT_ORIGIN, ready.origin, spec.position_enu_m) <= 0.5, spec

    offsets_ms = _boot_clock_offsets_ms({v.sysid: v.monitor_connection for v in swarm.instances})
    order = [vehicle.sysid for vehicle in swarm.instances]  # boot order
    gaps_s = [(offsets_ms[a] - offsets_ms[b]) / 1000.0 for a, b in itertools.pairwise(order)]
    print("clock gaps between consecutive boots: " + ", ".join(f"{gap:.2f} s" for gap in gaps_s))
    for gap_s in gaps_s:
        assert gap_s == pytest.approx(STAGGER_S, abs=1.5)
