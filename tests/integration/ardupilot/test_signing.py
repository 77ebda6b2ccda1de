"""A signed link to ArduPilot's Copter SITL: SETUP_SIGNING over SERIAL0, then signed traffic.

ArduPilot (GCS_Signing.cpp) keeps one key for every channel once SETUP_SIGNING sets it, signs
everything it sends, and accepts an unsigned frame only on channel 0 (SERIAL0, taken to be a
secure USB link; in SITL the TCP port 5760 + 10 K) or of type RADIO_STATUS / RADIO (from radios,
which cannot sign). So the key goes in over SERIAL0 unsigned, and SERIAL1 and SERIAL2 then serve
signed frames only. No flight: signing needs no EKF, so this takes seconds, not the 45 s of a boot
to readiness.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from gcs.cli.main import main
from gcs.vehicle.link import VehicleLink
from gcs.vehicle.router import Router
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_framing import Framer
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from protocols.mavlink_signing import LinkSigning, Signer, passphrase_key, wall_timestamp
from tests.support.ardupilot import ArduPilotSwarm, InstanceSpec, mission_document, write_mission

pytestmark = [pytest.mark.integration, pytest.mark.ardupilot]

KEY = passphrase_key("swarm-gcs signing test")
TIMEOUT_S = 30.0


def _read(name: str) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_param_request_read_message(1, 1, name.encode("ascii"), -1)


def test_setup_signing_then_signed_traffic(ardupilot_swarm: Callable[..., ArduPilotSwarm]) -> None:
    vehicle = ardupilot_swarm([InstanceSpec(1, "L")]).instances[0]

    setup = VehicleLink(vehicle.connection, name="vehicle 1 SERIAL0")
    try:
        Router(setup, 1).wait_heartbeat(TIMEOUT_S)
        setup.send(mavlink.MAVLink_setup_signing_message(1, 1, list(KEY), wall_timestamp()))

        said: list[str] = []
        signed = VehicleLink(
            vehicle.monitor_connection, name="vehicle 1", signing=LinkSigning(KEY, link_id=1), say=said.append
        )
        try:
            router = Router(signed, 1)
            heartbeat = router.wait_heartbeat(TIMEOUT_S)  # through a signed-only gate
            assert heartbeat.get_signed()
            assert router.read_param("MAV_SYSID") == 1.0  # our signed request obeyed
            counters = signed.signing_counters
            assert counters is not None and counters.signed > 0
            assert counters.bad_signatures == 0 and counters.replays == 0
        finally:
            signed.close()

        # SERIAL2, unsigned then signed requests on one stream: ArduPilot handles a channel's
        # bytes in order, so the signed one's answer comes after any answer to the unsigned one.
        # (ArduPilot also broadcasts PARAM_VALUE when calibration changes a parameter.)
        probe: Any = mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{vehicle.extra_port}", source_system=GCS_SYSTEM_ID, autoreconnect=False
        )
        try:
            probe.setup_signing(KEY, sign_outgoing=False, link_id=2)  # to check ArduPilot's signatures
            probe.write(Framer(GCS_SYSTEM_ID, GCS_COMPONENT_ID).frame(_read("MAV_SYSID")))
            genuine = Framer(GCS_SYSTEM_ID, GCS_COMPONENT_ID, Signer(KEY, 2, wall_timestamp))
            probe.write(genuine.frame(_read("FRAME_CLASS")))
            answered = []
            while not answered or answered[-1] != "FRAME_CLASS":
                reply = probe.recv_match(type="PARAM_VALUE", blocking=True, timeout=TIMEOUT_S)
                assert reply is not None, f"no PARAM_VALUE within {TIMEOUT_S} s (got {answered})"
                assert reply.get_signed()
                if reply.param_id in ("MAV_SYSID", "FRAME_CLASS"):  # not a calibration's broadcast
                    answered.append(reply.param_id)
            assert answered == ["FRAME_CLASS"]  # the unsigned request was ignored
        finally:
            probe.close()
    finally:
        setup.close()


def _signed_heartbeat(connection: str, key: bytes) -> bool:
    """Whether the vehicle's heartbeat on ``connection`` passes a signed-only gate holding ``key``."""
    link = VehicleLink(connection, name="vehicle 1", signing=LinkSigning(key, link_id=7))
    try:
        return bool(Router(link, 1).wait_heartbeat(TIMEOUT_S).get_signed())
    finally:
        link.close()


def _mission_with_key(tmp_path: Path, swarm: ArduPilotSwarm, passphrase: str, name: str) -> Path:
    key_file = tmp_path / f"{name}.key"
    key_file.write_text(passphrase + "\n")
    key_file.chmod(0o600)
    base = {  # a mission of the one vehicle, for its connection and key: nothing here flies
        "swarm": "signing",
        "formations": {"single": {"kind": "custom", "offsets_m": {"L": [0.0, 0.0, 0.0]}}},
        "reference": {"goal_m": [0.0, 5.0, 5.0]},
    }
    document = mission_document(
        swarm.instances, origin=swarm.origin, base=base, autopilot={"signing": {"key_file": str(key_file)}}
    )
    return write_mission(tmp_path / f"{name}.yaml", document)


def test_swarm_gcs_signing_gives_the_mission_key_and_only_a_trusted_link_changes_it(
    ardupilot_swarm: Callable[..., ArduPilotSwarm], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`swarm-gcs signing` on the mission's own connection (SERIAL0) keys a fresh vehicle, which then
    signs everything with the mission's key; over SERIAL1 another key is refused by the vehicle,
    which the command says and exits 1 for; over SERIAL0 it is taken."""
    swarm = ardupilot_swarm([InstanceSpec(1, "L", role="leader")])
    vehicle = swarm.instances[0]
    first = _mission_with_key(tmp_path, swarm, "the swarm's first passphrase", "first")
    assert main(["signing", str(first)]) == 0
    assert "vehicle 1 (L): key set over tcp:" in capsys.readouterr().out
    assert _signed_heartbeat(vehicle.monitor_connection, passphrase_key("the swarm's first passphrase"))

    second = _mission_with_key(tmp_path, swarm, "another passphrase", "second")
    over_radio = ["signing", str(second), "--vehicle", "1", "--connection", vehicle.monitor_connection]
    assert main([*over_radio, "--timeout", "4"]) == 1
    err = capsys.readouterr().err
    assert "vehicle 1 (L): the key did not take" in err and "signed with another key" in err
    assert _signed_heartbeat(vehicle.monitor_connection, passphrase_key("the swarm's first passphrase"))

    assert main(["signing", str(second)]) == 0  # SERIAL0: the link ArduPilot trusts for keys
    assert _signed_heartbeat(vehicle.monitor_connection, passphrase_key("another passphrase"))
