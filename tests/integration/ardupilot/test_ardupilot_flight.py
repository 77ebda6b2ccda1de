"""The GCS flies ArduPilot's real Copter firmware (SITL): one vehicle, the paper's S1 diamond, faults.

The acceptance tests of the GCS's real-autopilot work (in gcs/: per-vehicle clock mapping, the
mission frame from GPS_GLOBAL_ORIGIN, preflight readiness waits, GUIDED re-assert, arming with
STATUSTEXT reasons, the ArduPilot profile setting GUID_OPTIONS bit 3 when
``autopilot.configure``), written before it landed: they fail wherever a part of it is missing.
They use the public entry points only (``Supervisor(mission, out).run()``, ``swarm-gcs check``);
do not weaken them to pass. (Measured when this was written: all four passed against the GCS
work then in the tree, ArduCopter V4.7.0-dev 2598e9d4; the module took 213 s of wall time on two
shared cores, from the first boot to the last stop.)

Every vehicle the selected tests need is booted at once when the module starts (a freshly booted
ArduCopter needs about 45 s before it can arm; booting them one test after another would add
that per test): :func:`fleet` starts, in this order, the one-vehicle group (so that test (a)
meets a vehicle still booting), the pilot and refused-arm vehicles, then the S1 diamond booted
3 s apart so that the four clocks differ. Each group is its own ArduCopter processes; all are
stopped when the module ends, whatever happened.

What ArduPilot does here (measured by hand on this firmware, pymavlink on the monitor port):

* LOITER in flight with no RC transmitter (SITL's throttle input is 1000 µs, the bottom of the
  stick): an immediate full-rate descent, "SIM Hit ground at 2.4 m/s", disarmed about 12 s later.
  The pilot here therefore holds the throttle at mid stick with RC_CHANNELS_OVERRIDE, as a pilot
  taking over would, so the vehicle hovers in LOITER and the only fault is the mode change.
* ``BATT_ARM_VOLT 13`` (the SITL battery is at 12.6 V) keeps the pre-arm health bit clear and
  refuses an arm with COMMAND_ACK MAV_RESULT_FAILED and the STATUSTEXT "Arm: Battery 1 below
  minimum arming voltage"; every 30 s the same reason comes as "PreArm: Battery 1 below minimum
  arming voltage".
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.run.supervisor import RunResult, Supervisor
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink, mavutil
from tests.support.ardupilot import (
    ArduPilotInstance,
    ArduPilotSwarm,
    InstanceSpec,
    load_document,
    mission_document,
    specs_from_mission,
    write_mission,
)

pytestmark = [pytest.mark.integration, pytest.mark.ardupilot, pytest.mark.timeout(600)]

REPO_ROOT = Path(__file__).resolve().parents[3]
S1_MISSION = REPO_ROOT / "missions" / "paper-s1-diamond.yaml"
DIAMOND_STAGGER_S = 3.0
LOITER = 5  # ArduCopter custom modes (protocols/mavlink_profile.CopterMode)
GUIDED = 4
LAND = 9
REFUSAL_PARAMS = {"BATT_ARM_VOLT": 13.0}
REFUSAL_WORDS = "Battery 1 below minimum arming voltage"  # ArduPilot's own, after "Arm: " / "PreArm: "

# The fleet's groups, in boot order; a test names its group with @uses(...).
GROUPS: dict[str, Callable[[], dict[str, Any]]] = {
    # Off the origin, so that the GCS must place it with frame.origin, not its own EKF origin.
    "solo": lambda: {"specs": [InstanceSpec(1, "solo", (2.0, -3.0, 0.0), role="leader")]},
    "pilot": lambda: {"specs": [InstanceSpec(1, "P1", (0.0, 0.0, 0.0), role="leader")]},
    "refused": lambda: {
        "specs": [InstanceSpec(1, "R1", (0.0, 0.0, 0.0), role="leader", params=REFUSAL_PARAMS)]
    },
    "orphan": lambda: {"specs": [InstanceSpec(1, "O1", (0.0, 0.0, 0.0), role="leader")]},
    "diamond": lambda: {
        "specs": specs_from_mission(load_document(S1_MISSION)),
        "stagger_s": DIAMOND_STAGGER_S,
    },
}


def uses(group: str) -> Callable[[Callable[..., None]], Callable[..., None]]:
    """Mark a test with the fleet group it flies (the fleet boots only the groups selected tests use)."""

    def mark(test: Callable[..., None]) -> Callable[..., None]:
        test.ardupilot_group = group  # type: ignore[attr-defined]
        return test

    return mark


class Fleet:
    """The module's running groups, by name."""

    def __init__(self, swarms: dict[str, ArduPilotSwarm]) -> None:
        self.swarms = swarms

    def group(self, name: str) -> ArduPilotSwarm:
        return self.swarms[name]


@pytest.fixture(scope="module")
def fleet(request: pytest.FixtureRequest, arducopter: Path) -> Iterator[Fleet]:
    """Boot every group the selected tests of this module use, at once; stop them all at the end."""
    wanted = {
        getattr(getattr(item, "function", None), "ardupilot_group", None)
        for item in request.session.items
        if item.module is request.module
    }
    swarms: dict[str, ArduPilotSwarm] = {}
    started = time.monotonic()
    try:
        for name, options in GROUPS.items():
            if name in wanted:
                swarms[name] = ArduPilotSwarm(binary=arducopter, **options())
                swarms[name].start()
        yield Fleet(swarms)
    finally:
        for swarm in swarms.values():
            swarm.stop()
        print(
            f"\nArduPilot flight group: {time.monotonic() - started:.0f} s wall from first boot to last stop"
        )


def _one_leg_mission(instance: ArduPilotInstance, swarm: str, **autopilot: Any) -> dict[str, Any]:
    """Climb to 5 m at 1 m/s above the start, fly 10 m north at 1 m/s, land."""
    x, y, _z = instance.spec.position_enu_m
    return {
        "swarm": swarm,
        "formations": {"single": {"kind": "custom", "offsets_m": {instance.spec.name: [0.0, 0.0, 0.0]}}},
        "topology": {"kind": "complete"},
        "reference": {
            "goal_m": [x, y + 10.0, 5.0],
            "climb_altitude_m": 5.0,
            "climb_speed_mps": 1.0,
            "cruise_speed_mps": 1.0,
            "acceptance_radius_m": 0.2,
        },
        "safety": {"geofence": {"min_m": [-20.0, -20.0, 0.0], "max_m": [20.0, 30.0, 15.0]}},
        "timing": {"seed": 1, "time_limit_s": 120.0},
        "autopilot": {"configure": True, **autopilot},
        "outputs": {"directory": "unused", "plots": False},
    }


def _write(tmp_path: Path, swarm: ArduPilotSwarm, base: dict[str, Any]) -> Path:
    return write_mission(
        tmp_path / "mission.yaml", mission_document(swarm.instances, origin=swarm.origin, base=base)
    )


def _fly(mission: Path, out: Path) -> RunResult:
    started = time.monotonic()
    result = Supervisor(mission, out).run()
    wall_s = time.monotonic() - started
    print(f"\nrun of {mission.name}: ok={result.ok} in {wall_s:.0f} s wall; {result.reasons}")
    return result


def _armed_now(instance: ArduPilotInstance, timeout_s: float = 5.0) -> bool:
    """Whether the vehicle's next HEARTBEAT, read on its monitor port, says armed."""
    link = mavutil.mavlink_connection(instance.monitor_connection, source_system=254, source_component=194)
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            beat = link.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if (
                beat is not None
                and beat.get_srcSystem() == instance.sysid
                and beat.type != mavlink.MAV_TYPE_GCS
            ):
                return bool(beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        raise AssertionError(f"no HEARTBEAT from sysid {instance.sysid} on {instance.monitor_connection}")
    finally:
        link.close()


def _names_vehicle(text: str, instance: ArduPilotInstance) -> bool:
    name = re.escape(instance.spec.name)
    return bool(re.search(rf"\b{name}\b|\b(vehicle|sysid|system id) {instance.sysid}\b", text, re.IGNORECASE))


# --- (a) one vehicle ---------------------------------------------------------------------------


@uses("solo")
def test_one_freshly_booted_vehicle_checks_flies_a_leg_and_lands_disarmed(fleet, tmp_path):
    swarm = fleet.group("solo")
    (vehicle,) = swarm.instances
    mission = _write(tmp_path, swarm, _one_leg_mission(vehicle, "ardupilot-solo"))

    check = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "check", str(mission)], capture_output=True, text=True, check=False
    )
    assert check.returncode == 0, check.stdout + check.stderr
    assert "ok" in check.stdout

    result = _fly(mission, tmp_path / "run")
    assert result.ok, result.reasons
    assert result.metrics["goal"]["error_m"] <= 0.2, result.metrics["goal"]
    assert result.metrics["collisions"]["count"] == 0, result.metrics["collisions"]
    assert result.outcomes[vehicle.sysid].landed, result.outcomes[vehicle.sysid]
    assert not _armed_now(vehicle), "the vehicle is still armed after the run"


# --- (b) the paper's S1 diamond -----------------------------------------------------------------


@uses("diamond")
def test_s1_diamond_on_four_ardupilots_with_their_own_clocks_and_homes(fleet, tmp_path):
    swarm = fleet.group("diamond")
    base = load_document(S1_MISSION)
    # Everything flown is S1's (vehicles, offsets, goal, speeds); only the limit grows: a real
    # autopilot's preflight and its LAND (0.5 m/s from 10 m) come on top of S1's 30 s of flight.
    base["timing"] = {**base["timing"], "time_limit_s": 180.0}
    base["swarm"] = "ardupilot-s1"
    mission = _write(tmp_path, swarm, base)

    result = _fly(mission, tmp_path / "run")
    assert result.ok, result.reasons
    assert result.metrics["formation"]["steady_state_rms_m"] <= 0.05, result.metrics["formation"]
    assert result.metrics["goal"]["error_m"] <= 0.2, result.metrics["goal"]
    for vehicle in swarm.instances:
        assert result.outcomes[vehicle.sysid].landed, result.outcomes[vehicle.sysid]


# --- (c) faults: a pilot takes over, an arm is refused ----------------------------------------


class Pilot(threading.Thread):
    """A pilot on the vehicle's second port (SERIAL1): after lift-off, takes over in LOITER, then lands.

    Holds the throttle at mid stick (RC_CHANNELS_OVERRIDE from system id 255, which ArduPilot
    takes from its GCS id; roll, pitch, yaw centred, channels 5-8 untouched so that the mode
    channel does not switch), switches to LOITER ``after_liftoff_s`` after the vehicle first
    climbs past 1 m, keeps it there ``hold_s``, then switches to LAND and lets go once disarmed.
    ``modes`` records (wall time, custom mode) of every HEARTBEAT mode change it saw.
    The test stops it once the run is over (the module's teardown kills the autopilot anyway).
    """

    def __init__(
        self, instance: ArduPilotInstance, after_liftoff_s: float = 3.0, hold_s: float = 8.0
    ) -> None:
        super().__init__(name="pilot", daemon=True)
        self.instance = instance
        self.after_liftoff_s = after_liftoff_s
        self.hold_s = hold_s
        self.stop_event = threading.Event()
        self.modes: list[tuple[float, int]] = []
        self.switched_at: float | None = None
        self.mode_ack: int | None = None
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            self._fly()
        except BaseException as error:  # surfaced by the test
            self.error = error

    def _fly(self) -> None:
        sysid = self.instance.sysid
        link = mavutil.mavlink_connection(
            self.instance.monitor_connection, source_system=255, source_component=1
        )
        link.mav.command_long_send(
            sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e5, 0, 0, 0, 0, 0,
        )  # fmt: skip
        liftoff_at = landing_at = None
        armed = False
        try:
            while not self.stop_event.is_set():
                now = time.monotonic()
                message = link.recv_match(blocking=True, timeout=0.1)
                if message is not None:
                    kind = message.get_type()
                    if kind == "HEARTBEAT" and message.get_srcSystem() == sysid:
                        armed = bool(message.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                        if not self.modes or self.modes[-1][1] != message.custom_mode:
                            self.modes.append((now, message.custom_mode))
                    elif kind == "GLOBAL_POSITION_INT" and liftoff_at is None and message.relative_alt > 1000:
                        liftoff_at = now
                    elif kind == "COMMAND_ACK" and message.command == mavlink.MAV_CMD_DO_SET_MODE:
                        self.mode_ack = message.result
                if liftoff_at is None:
                    continue
                if landing_at is not None and not armed:
                    return
                link.mav.rc_channels_override_send(
                    sysid, 1, 1500, 1500, 1500, 1500, *([65535] * 4), *([0] * 10)
                )  # mid stick on 1-4 (about 10 Hz with the read timeout)
                if self.switched_at is None and now - liftoff_at >= self.after_liftoff_s:
                    self._set_mode(link, LOITER)
                    self.switched_at = now
                elif self.switched_at and landing_at is None and now - self.switched_at >= self.hold_s:
                    self._set_mode(link, LAND)
                    landing_at = now
        finally:
            link.close()

    def _set_mode(self, link: Any, mode: int) -> None:
        sysid = self.instance.sysid
        flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        link.mav.command_long_send(sysid, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, flag, mode, 0, 0, 0, 0, 0)
        link.mav.set_mode_send(sysid, flag, mode)

    def timeline(self) -> list[tuple[float, int]]:
        """(seconds from the take-over, custom mode) of every mode seen."""
        start = self.switched_at if self.switched_at is not None else 0.0
        return [(round(at - start, 1), mode) for at, mode in self.modes]

    def modes_after_switch(self) -> list[int]:
        return [mode for at, mode in self.modes if self.switched_at is not None and at >= self.switched_at]


@uses("pilot")
def test_a_pilot_switching_to_loiter_in_flight_fails_the_run_naming_the_vehicle_and_the_mode(fleet, tmp_path):
    swarm = fleet.group("pilot")
    (vehicle,) = swarm.instances
    mission = _write(tmp_path, swarm, _one_leg_mission(vehicle, "ardupilot-pilot"))

    pilot = Pilot(vehicle)
    pilot.start()
    try:
        result = _fly(mission, tmp_path / "run")
    finally:
        pilot.stop_event.set()
        pilot.join(30.0)
    print(f"pilot saw modes (s after take-over, custom mode): {pilot.timeline()}")
    assert pilot.error is None, pilot.error
    # The take-over happened as meant (else the test proves nothing).
    assert pilot.switched_at is not None, f"the vehicle never lifted off; modes seen {pilot.modes}"
    assert pilot.mode_ack == mavlink.MAV_RESULT_ACCEPTED, pilot.mode_ack
    after = pilot.modes_after_switch()
    assert LOITER in after, pilot.modes

    assert not result.ok
    # Named as the GCS sees it, e.g. "vehicle 1 (P1) left GUIDED: it is in LOITER (...)".
    assert any(
        _names_vehicle(reason, vehicle) and re.search("loiter", reason, re.I) for reason in result.reasons
    ), f"no reason names {vehicle.spec.name} and its change to LOITER: {result.reasons}"
    # The pilot keeps the vehicle: the GCS does not take it back into GUIDED after the take-over.
    assert GUIDED not in after[after.index(LOITER) :], pilot.modes


@uses("refused")
def test_a_refused_arm_fails_the_run_with_ardupilots_own_words(fleet, tmp_path):
    swarm = fleet.group("refused")
    (vehicle,) = swarm.instances
    # Short readiness wait: the vehicle is booted with the module, and whether the GCS gives up
    # waiting for the pre-arm bit or tries to arm, ArduPilot has said why by then.
    mission = _write(
        tmp_path, swarm, _one_leg_mission(vehicle, "ardupilot-refused", readiness_timeout_s=60.0)
    )

    # A failed preflight comes back either as the run's reasons or as the Supervisor's documented
    # UserError ("preflight failed: ..."): what matters is what the user reads.
    try:
        result = _fly(mission, tmp_path / "run")
    except UserError as error:
        reasons = [str(error)]
    else:
        assert not result.ok
        reasons = result.reasons
    assert any(REFUSAL_WORDS in reason for reason in reasons), reasons
    assert any(_names_vehicle(reason, vehicle) for reason in reasons), reasons
    assert not _armed_now(vehicle)


# --- when the GCS dies --------------------------------------------------------------------------


@uses("orphan")
def test_a_vehicle_whose_gcs_dies_in_flight_lands_by_itself(fleet, tmp_path):
    """`autopilot.configure` with the default `gcs_failsafe: land` sets FS_GCS_ENABLE to Land: the
    GCS process killed outright in flight (SIGKILL: no landing command, no goodbye), the vehicle
    sees no GCS heartbeat for FS_GCS_TIMEOUT (5 s), enters LAND by itself and disarms on the ground."""
    swarm = fleet.group("orphan")
    (vehicle,) = swarm.instances
    base = _one_leg_mission(vehicle, "ardupilot-orphan")
    base["reference"]["goal_m"] = [0.0, 40.0, 6.0]  # long enough to be killed on the way
    base["reference"]["climb_altitude_m"] = 6.0
    base["safety"]["geofence"]["max_m"] = [20.0, 50.0, 15.0]
    mission = _write(tmp_path, swarm, base)
    gcs = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "run", str(mission), "--out", str(tmp_path / "run")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    monitor = mavutil.mavlink_connection(vehicle.monitor_connection, source_system=254, source_component=193)
    try:
        monitor.mav.command_long_send(
            vehicle.sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 200_000, 0, 0, 0, 0, 0,
        )  # fmt: skip
        killed_at = landing_at = None
        altitude_m, deadline = 0.0, time.monotonic() + 240.0
        while time.monotonic() < deadline:
            message = monitor.recv_match(
                type=["HEARTBEAT", "GLOBAL_POSITION_INT"], blocking=True, timeout=1.0
            )
            if message is None or message.get_srcSystem() != vehicle.sysid:
                continue
            if message.get_type() == "GLOBAL_POSITION_INT":
                altitude_m = message.relative_alt / 1000.0
                continue
            if message.type == mavlink.MAV_TYPE_GCS:
                continue
            armed = bool(message.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if killed_at is None and armed and message.custom_mode == GUIDED and altitude_m > 5.0:
                os.killpg(gcs.pid, signal.SIGKILL)
                killed_at = time.monotonic()
            elif killed_at is not None and landing_at is None and message.custom_mode == LAND:
                landing_at = time.monotonic()
            elif landing_at is not None and not armed:
                break
        assert killed_at is not None, "the vehicle never climbed past 5 m in GUIDED"
        assert landing_at is not None, "the vehicle did not enter LAND after its GCS died"
        assert 4.0 <= landing_at - killed_at <= 10.0  # FS_GCS_TIMEOUT 5 s, heartbeats 1 Hz
        assert not armed and altitude_m < 0.5, "it did not land and disarm"
        print(f"\nGCS killed at 5+ m: LAND {landing_at - killed_at:.1f} s later, disarmed on the ground")
    finally:
        monitor.close()
        if gcs.poll() is None:
            os.killpg(gcs.pid, signal.SIGKILL)
        gcs.wait()
