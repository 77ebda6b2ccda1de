"""The GCS vehicle link with MAVLink 2 signing, over UDP from a pymavlink "vehicle": signed-only
refuses unsigned and wrongly signed frames (counted, reported, never logged), a forged future
timestamp does not lock the vehicle out (pymavlink's own check would), what the link sends is
signed; and the paper's S1 flown signed-only end to end on the built-in SITL."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from gcs.results.logs import tlog_path
from gcs.run.sitl_process import signing_arguments
from gcs.run.supervisor import Supervisor
from gcs.vehicle.link import Received, VehicleLink, link_signing
from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_frames import IFLAG_SIGNED, MAGIC_V2, read_tlog_frames
from protocols.mavlink_framing import Framer
from protocols.mavlink_profile import GCS_SYSTEM_ID
from protocols.mavlink_signing import LinkSigning, Signer, wall_timestamp
from protocols.mission import load_mission
from tests.scenarios.conftest import edited_mission

pytestmark = pytest.mark.integration

KEY = bytes(range(3, 35))
OTHER_KEY = bytes(range(90, 122))
ATTITUDE_ID = mavlink.MAVLINK_MSG_ID_ATTITUDE


def _attitude(t_ms: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_attitude_message(t_ms, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0)


class SignedLink:
    """A signed UDP link (``udpin``) and a pymavlink vehicle (``udpout``) sending to it with the key."""

    def __init__(self, accept_unsigned: bool = False) -> None:
        self.sink: list[Received] = []
        self.said: list[str] = []
        self.link = VehicleLink(
            "udpin:127.0.0.1:0",
            name="vehicle 2",
            sink=self.sink.append,
            signing=LinkSigning(KEY, link_id=2, accept_unsigned=accept_unsigned),
            say=self.said.append,
        )
        port = self.link._conn.port.getsockname()[1]
        self.vehicle = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=2, source_component=1
        )
        self.vehicle.setup_signing(KEY, sign_outgoing=True, link_id=0)

    def send(self, data: bytes) -> list[Received]:
        """One datagram from the vehicle, and what one read of it gave."""
        self.vehicle.write(data)
        assert self.link.wait_readable(5.0), "the datagram never arrived"
        return self.link.read({ATTITUDE_ID})

    def genuine(self, t_ms: int) -> bytes:
        return _attitude(t_ms).pack(self.vehicle.mav)

    def close(self) -> None:
        self.link.close()
        self.vehicle.close()


@pytest.fixture
def signed() -> Iterator[SignedLink]:
    link = SignedLink()
    yield link
    link.close()


def test_genuine_signed_frames_are_decoded_and_logged(signed: SignedLink) -> None:
    servo = mavlink.MAVLink_servo_output_raw_message(20000, 0, 1500, 1510, 1520, 1530, 0, 0, 0, 0)
    received = signed.send(signed.genuine(20) + servo.pack(signed.vehicle.mav))
    assert [m.get_type() for m in received] == ["ATTITUDE", "SERVO_OUTPUT_RAW"]
    assert received[0].get_signed() and received[0].pitch == pytest.approx(-0.2)
    assert len(signed.sink) == 2 and signed.link.signing_counters.signed == 2
    assert signed.said == []


@pytest.mark.parametrize(
    ("frame", "counter", "words"),
    [
        (Framer(2, 1).frame(_attitude(20)), "refused_unsigned", "1 unsigned frame(s) refused"),
        (
            _attitude(20).pack(mavlink.MAVLink(None, 2, 1), force_mavlink1=True),
            "refused_unsigned",
            "unsigned",
        ),
        (
            Framer(2, 1, Signer(OTHER_KEY, 0, wall_timestamp)).frame(_attitude(20)),
            "bad_signatures",
            "1 frame(s) with a bad signature refused",
        ),
    ],
    ids=["unsigned", "mavlink1", "wrong-key"],
)
def test_signed_only_refuses_counts_and_reports(
    signed: SignedLink, frame: bytes, counter: str, words: str
) -> None:
    assert signed.send(frame) == []
    assert signed.sink == []  # a refused frame is not logged either
    assert getattr(signed.link.signing_counters, counter) == 1
    assert len(signed.said) == 1 and signed.said[0].startswith("vehicle 2: ") and words in signed.said[0]
    assert signed.link.bad_frames == 0  # refused, not garbage


def test_a_forged_future_timestamp_does_not_lock_the_vehicle_out(signed: SignedLink) -> None:
    assert len(signed.send(signed.genuine(20))) == 1
    forged = signed.genuine(40)[:-12] + ((1 << 48) - 1).to_bytes(6, "little") + bytes(6)
    assert signed.send(forged) == []
    later = [signed.send(signed.genuine(t_ms)) for t_ms in (60, 80, 100)]
    assert [[m.time_boot_ms for m in r] for r in later] == [[60], [80], [100]]
    counters = signed.link.signing_counters
    assert (counters.signed, counters.bad_signatures, counters.replays) == (4, 1, 0)


def test_a_replay_is_refused(signed: SignedLink) -> None:
    frame = signed.genuine(20)
    assert len(signed.send(frame)) == 1
    assert signed.send(frame) == []
    assert signed.link.signing_counters.replays == 1


def test_accepting_unsigned_frames() -> None:
    link = SignedLink(accept_unsigned=True)
    try:
        assert len(link.send(Framer(2, 1).frame(_attitude(20)))) == 1
        assert link.send(Framer(2, 1, Signer(OTHER_KEY, 0, wall_timestamp)).frame(_attitude(40))) == []
        assert (link.link.signing_counters.unsigned, link.link.signing_counters.bad_signatures) == (1, 1)
    finally:
        link.close()


def test_what_the_link_sends_is_signed_with_its_link_id(signed: SignedLink) -> None:
    signed.send(signed.genuine(20))  # the udpin link learns where the vehicle is
    signed.link.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    heartbeat = signed.vehicle.recv_match(type="HEARTBEAT", blocking=True, timeout=5.0)
    assert heartbeat is not None and heartbeat.get_signed()  # pymavlink checked it with the key
    assert heartbeat.get_msgbuf()[-13] == 2


def test_a_missing_key_file_is_one_line_naming_it(tmp_path: Path) -> None:
    def sign(document: dict) -> None:
        document["autopilot"] = {"signing": {"key_file": str(tmp_path / "absent.key")}}

    mission = load_mission(edited_mission("paper-s1-diamond", tmp_path / "signed.yaml", sign))
    with pytest.raises(UserError, match=r"^signing key file .*absent\.key: cannot open it \(No such file"):
        link_signing(mission, 1)


def _signed_frames(tlog: Path, sender: int) -> tuple[int, int]:
    """(signed, all) frames of one sender (a vehicle, or the GCS: the tlog holds both directions)."""
    frames = read_tlog_frames(tlog.read_bytes(), list(mavlink.mavlink_map))
    starts = frames.start[(frames.header == 10) & (frames.src_system == sender)]
    data = frames.data
    signed = sum(1 for s in starts.tolist() if data[s] == MAGIC_V2 and data[s + 2] & IFLAG_SIGNED)
    return signed, int((frames.src_system == sender).sum())


def test_s1_flies_signed_only_on_the_built_in_sitl(tmp_path: Path) -> None:
    key_file = tmp_path / "swarm.key"
    key_file.write_text("a passphrase for the swarm\n")
    key_file.chmod(0o600)

    def sign(document: dict) -> None:
        document["autopilot"] = {"signing": {"key_file": str(key_file)}}
        document["outputs"] = {**document.get("outputs", {}), "plots": False}  # the flight is the test

    mission = edited_mission("paper-s1-diamond", tmp_path / "s1-signed.yaml", sign)
    arguments = signing_arguments(load_mission(mission))
    assert arguments[-5:] == ["--signing-required", "1", "2", "3", "4"]  # the SITL is signed-only too
    result = Supervisor(mission, tmp_path / "run").run()
    assert result.ok, result.reasons
    metrics = json.loads((result.out_dir / "metrics.json").read_text())
    assert metrics["goal"]["error_m"] <= 0.2 and metrics["collisions"]["count"] == 0
    for sysid in (1, 2, 3, 4):
        for sender in (sysid, GCS_SYSTEM_ID):  # every frame the vehicle and the GCS sent was signed
            signed, total = _signed_frames(tlog_path(result.out_dir, sysid), sender)
            assert total > 1000 and signed == total, (sysid, sender, signed, total)
    sitl_log = (result.out_dir / "sitl.log").read_text()
    assert "refused" not in sitl_log  # the SITL refused nothing: the GCS signed all it sent
