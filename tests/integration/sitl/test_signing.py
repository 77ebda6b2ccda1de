"""The built-in SITL with a signing key, over TCP from pymavlink clients: what it sends is signed
(a keyed pymavlink client, which refuses anything else, hears it), and in signed-only mode it
refuses unsigned, MAVLink 1, wrongly signed and replayed frames, and a forged future timestamp
does not lock the genuine GCS out.

Each case sends its frame as a PARAM_REQUEST_READ of parameter index 0, then a genuine signed
request of index 1 on the same TCP stream: the vehicle handles the stream in order, so the
answers up to index 1's say whether the case's frame was obeyed, without waiting for a silence.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from protocols.mavlink_dialect import mavlink, mavutil
from protocols.mavlink_framing import Framer
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from protocols.mavlink_signing import LinkSigning, Signer, SigningCounters, wall_timestamp
from tests.integration.sitl.conftest import LOCALHOST, RunningSimulator, wait_for

pytestmark = pytest.mark.integration

KEY = bytes(range(7, 39))
OTHER_KEY = bytes(range(70, 102))


def _read(index: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_param_request_read_message(1, 1, b"", index)


def _genuine() -> Framer:
    return Framer(GCS_SYSTEM_ID, GCS_COMPONENT_ID, Signer(KEY, 0, wall_timestamp))


def _unsigned() -> bytes:
    return Framer(GCS_SYSTEM_ID, GCS_COMPONENT_ID).frame(_read(0))


def _mavlink1() -> bytes:
    return _read(0).pack(mavlink.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID), force_mavlink1=True)


def _wrong_key() -> bytes:
    return Framer(GCS_SYSTEM_ID, GCS_COMPONENT_ID, Signer(OTHER_KEY, 0, wall_timestamp)).frame(_read(0))


def _bit_flipped_signature() -> bytes:
    frame = _genuine().frame(_read(0))
    return frame[:-1] + bytes((frame[-1] ^ 0x01,))


class Client:
    """A keyed pymavlink client (it refuses unsigned or badly signed frames from the vehicle)."""

    def __init__(self, running: RunningSimulator) -> None:
        self.running = running
        self.connection = mavutil.mavlink_connection(
            f"tcp:{LOCALHOST}:{running.tcp_port(0)}",
            source_system=GCS_SYSTEM_ID,
            source_component=GCS_COMPONENT_ID,
            autoreconnect=False,
        )
        self.connection.setup_signing(KEY, sign_outgoing=False, link_id=0)
        self.genuine = _genuine()

    def answered(self, *frames: bytes) -> list[int]:
        """Send ``frames``, then a genuine request of index 1; the indices answered up to it."""
        for frame in frames:
            self.connection.write(frame)
        self.connection.write(self.genuine.frame(_read(1)))
        answered: list[int] = []
        while not answered or answered[-1] != 1:
            answered.append(int(wait_for(self.connection, "PARAM_VALUE").param_index))
        return answered

    @property
    def counters(self) -> SigningCounters:
        counters = self.running.sim.endpoints[0].signing_counters
        assert counters is not None
        return counters


@pytest.fixture
def signed_only(sitl_factory: Callable[..., RunningSimulator]) -> Iterator[Client]:
    running = sitl_factory(1, speedup=5.0, signing={1: LinkSigning(KEY, 0, accept_unsigned=False)})
    client = Client(running)
    yield client
    client.connection.close()


def test_the_vehicle_signs_what_it_sends(signed_only: Client) -> None:
    heartbeat = wait_for(signed_only.connection, "HEARTBEAT")
    assert heartbeat.get_signed()  # pymavlink with the key checked the signature
    assert signed_only.connection.mav.signing.goodsig_count > 0
    assert signed_only.connection.mav.signing.badsig_count == 0


@pytest.mark.parametrize(
    ("make", "counter"),
    [
        (_unsigned, "refused_unsigned"),
        (_mavlink1, "refused_unsigned"),
        (_wrong_key, "bad_signatures"),
        (_bit_flipped_signature, "bad_signatures"),
    ],
    ids=["unsigned", "mavlink1", "wrong-key", "flipped-signature-bit"],
)
def test_signed_only_refuses_and_counts(signed_only: Client, make: Callable[[], bytes], counter: str) -> None:
    assert signed_only.answered(make()) == [1]
    assert getattr(signed_only.counters, counter) == 1
    assert signed_only.counters.refused == 1


def test_a_replayed_frame_is_refused(signed_only: Client) -> None:
    frame = signed_only.genuine.frame(_read(0))
    assert signed_only.answered(frame) == [0, 1]
    assert signed_only.answered(frame) == [1]
    assert signed_only.counters.replays == 1


def test_a_forged_future_timestamp_does_not_lock_the_gcs_out(signed_only: Client) -> None:
    genuine = signed_only.genuine.frame(_read(0))
    forged = genuine[:-12] + ((1 << 48) - 1).to_bytes(6, "little") + bytes(6)
    assert signed_only.answered(forged) == [1]  # the forgery refused, the genuine frame after it obeyed
    assert signed_only.answered(signed_only.genuine.frame(_read(0))) == [0, 1]
    counters = signed_only.counters
    assert (counters.bad_signatures, counters.replays, counters.signed) == (1, 0, 3)


def test_accepting_unsigned_frames_still_refuses_wrong_signatures(
    sitl_factory: Callable[..., RunningSimulator],
) -> None:
    running = sitl_factory(1, speedup=5.0, signing={1: LinkSigning(KEY, 0, accept_unsigned=True)})
    client = Client(running)
    try:
        assert client.answered(_unsigned()) == [0, 1]
        assert client.answered(_wrong_key()) == [1]
        assert (client.counters.unsigned, client.counters.bad_signatures) == (1, 1)
    finally:
        client.connection.close()


def test_without_a_key_signed_frames_are_taken_as_unsigned(sitl_factory: Callable[..., Any]) -> None:
    running = sitl_factory(1, speedup=5.0)
    connection = mavutil.mavlink_connection(
        f"tcp:{LOCALHOST}:{running.tcp_port(0)}", source_system=GCS_SYSTEM_ID, autoreconnect=False
    )
    try:
        connection.write(_wrong_key())
        assert int(wait_for(connection, "PARAM_VALUE").param_index) == 0
        assert running.sim.endpoints[0].signing_counters is None
        assert not wait_for(connection, "HEARTBEAT").get_msgbuf()[2] & mavlink.MAVLINK_IFLAG_SIGNED
    finally:
        connection.close()


@pytest.mark.parametrize(
    ("arguments", "words"),
    [
        (["--signing-key", "{open_key}"], "is open to other users (mode 0644); make it private"),
        (["--signing-key", "1={key}", "--signing-required", "2"], "vehicle 2 has no --signing-key"),
    ],
    ids=["open-key-file", "required-without-key"],
)
def test_the_cli_refuses_bad_signing_options_in_one_line(
    tmp_path: Path, arguments: list[str], words: str
) -> None:
    key, open_key = tmp_path / "private.key", tmp_path / "open.key"
    for path, mode in ((key, 0o600), (open_key, 0o644)):
        path.write_bytes(KEY)
        path.chmod(mode)
    command = [sys.executable, "-m", "gcs.cli", "sitl", "--count", "2", "--tcp-base-port", "0"]
    command += [a.format(key=key, open_key=open_key) for a in arguments]
    result = subprocess.run(command, capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("swarm-gcs sitl: error: ") and words in lines[0]
