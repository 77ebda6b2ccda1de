"""MAVLink 2 signing helpers: key files, timestamps, signing as pymavlink signs, the receiving gate,
and pymavlink's timestamp flaw next to the gate that guards against it."""

from __future__ import annotations

import datetime
import hashlib
import os
from collections.abc import Callable
from pathlib import Path

import pytest

from protocols.errors import UserError
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_framing import Framer, decode_frame, decode_whole_frame_values
from protocols.mavlink_signing import (
    NEW_STREAM_WINDOW_TICKS,
    LinkSigning,
    Signer,
    SigningGate,
    load_key,
    passphrase_key,
    signing_timestamp,
)

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))
NOW = 38_000_000_000_000  # a signing timestamp in 2027
SETPOINT = mavlink.MAVLink_set_attitude_target_message(20, 2, 1, 7, (1.0, 0.0, 0.0, 0.0), 0, 0, 0, 0.5)


def _pymavlink_sender(key: bytes, timestamp: int, link_id: int = 3) -> mavlink.MAVLink:
    sender = mavlink.MAVLink(None, 255, 190)
    sender.signing.secret_key, sender.signing.sign_outgoing = key, True
    sender.signing.link_id, sender.signing.timestamp = link_id, timestamp
    return sender


def _key_file(tmp_path: Path, data: bytes, mode: int = 0o600) -> Path:
    path = tmp_path / "swarm.key"
    path.write_bytes(data)
    path.chmod(mode)
    return path


# ---- key files ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("contents", "key"),
    [
        (KEY, KEY),
        (KEY.hex().encode() + b"\n", KEY),
        (b"  " + KEY.hex().upper().encode() + b"\r\n", KEY),
        (b"correct horse battery staple\n", hashlib.sha256(b"correct horse battery staple").digest()),
        (b"x" * 32, hashlib.sha256(b"x" * 32).digest()),  # 32 printable bytes: a passphrase
        ("pâté fort\n".encode(), hashlib.sha256("pâté fort".encode()).digest()),
    ],
    ids=["raw", "hex", "hex-upper-crlf", "passphrase", "32-char-passphrase", "utf8-passphrase"],
)
def test_a_key_file_holds_raw_bytes_hex_or_a_passphrase(tmp_path: Path, contents: bytes, key: bytes) -> None:
    assert load_key(_key_file(tmp_path, contents)) == key


def test_a_passphrase_gives_mavproxys_key() -> None:
    # MAVProxy's signing module: hashlib.sha256(passphrase.encode('utf-8')).digest()
    assert passphrase_key("swarm") == hashlib.sha256(b"swarm").digest()


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda tmp: tmp / "absent.key", "cannot open it (No such file or directory)"),
        (lambda tmp: _key_file(tmp, KEY, 0o644), "open to other users (mode 0644); make it private"),
        (lambda tmp: _key_file(tmp, KEY, 0o640), "open to other users (mode 0640)"),
        (lambda tmp: _key_file(tmp, KEY, 0o000), "cannot open it (Permission denied)"),
        (lambda tmp: _key_file(tmp, bytes(range(200, 231))), "holds 31 bytes of binary"),
        (lambda tmp: _key_file(tmp, b"\x00\xff" * 20), "holds 40 bytes of binary"),
        (lambda tmp: _key_file(tmp, b""), "is empty"),
        (lambda tmp: _key_file(tmp, b"\n"), "is empty"),
        (lambda tmp: _key_file(tmp, b"one\ntwo\n"), "more than one line"),
        (lambda tmp: _key_file(tmp, bytes(32)), "all zeros"),
        (lambda tmp: _key_file(tmp, b"0" * 64), "all zeros"),
        (lambda tmp: _key_file(tmp, b"a" * 5000), "too large"),
        (lambda tmp: tmp, "not a regular file"),
    ],
    ids=[
        "missing",
        "world-readable",
        "group-readable",
        "unreadable",
        "31-bytes",
        "40-bytes",
        "empty",
        "empty-line",
        "two-lines",
        "zero-key",
        "zero-hex",
        "large",
        "directory",
    ],
)
def test_a_bad_key_file_is_one_line_naming_it(
    tmp_path: Path, make: Callable[[Path], Path], words: str
) -> None:
    path = make(tmp_path)
    if words.startswith("cannot open it (Permission") and os.geteuid() == 0:
        pytest.skip("root reads any file")
    with pytest.raises(UserError) as raised:
        load_key(path)
    message = str(raised.value)
    assert message.startswith(f"signing key file {path}: ")
    assert words in message
    assert "\n" not in message


def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    path = tmp_path / "key.fifo"
    os.mkfifo(path, 0o600)
    with pytest.raises(UserError, match="not a regular file"):
        load_key(path)


def test_link_signing_never_shows_its_key() -> None:
    assert KEY.hex() not in repr(LinkSigning(KEY, 4)) and str(KEY) not in repr(LinkSigning(KEY, 4))


# ---- timestamps and signing -----------------------------------------------------------------


def test_timestamps_count_10_us_ticks_since_2015() -> None:
    epoch = datetime.datetime(2015, 1, 1, tzinfo=datetime.UTC).timestamp()
    assert signing_timestamp(epoch) == 0
    assert signing_timestamp(epoch + 1.0) == 100_000
    assert signing_timestamp(epoch + 86_400.00001) == 8_640_000_001
    assert signing_timestamp(0.0) == 0  # a clock before 2015 (an unset RTC) gives 0, not negative


def test_the_lean_framer_signs_exactly_as_pymavlink() -> None:
    framer = Framer(255, 190, Signer(KEY, 3, lambda: NOW))
    for k in range(3):  # a clock standing still: each frame one tick after the last
        sender = _pymavlink_sender(KEY, NOW + k)
        sender.seq = k
        assert framer.frame(SETPOINT) == SETPOINT.pack(sender)
    receiver = mavlink.MAVLink(None)
    receiver.signing.secret_key = KEY
    assert receiver.decode(bytearray(framer.frame(SETPOINT)))._signed


def test_the_signer_follows_the_clock_and_never_repeats_a_timestamp() -> None:
    now = [NOW]
    signer = Signer(KEY, 0, lambda: now[0])
    framer = Framer(1, 1, signer)
    stamps = []
    for step in (0, 0, 5, 0, 100):
        now[0] += step
        framer.frame(SETPOINT)
        stamps.append(signer.timestamp)
    assert stamps == [NOW, NOW + 1, NOW + 5, NOW + 6, NOW + 105]


def test_signed_frames_take_the_lean_decoders() -> None:
    frame = Framer(255, 190, Signer(KEY, 9, lambda: NOW)).frame(SETPOINT)
    message = decode_frame(frame)
    assert message is not None and message._signed and message._link_id == 9
    assert message.thrust == pytest.approx(0.5) and message.get_msgbuf() == frame
    assert decode_frame(frame[:-1]) is None  # the signature cut short
    ids = frozenset({SETPOINT.id})
    assert decode_whole_frame_values(frame, ids) is None  # no gate: pymavlink takes signed frames
    gate = SigningGate(KEY, accept_unsigned=False, now=lambda: NOW)
    wrong = Framer(255, 190, Signer(OTHER_KEY, 9, lambda: NOW)).frame(SETPOINT)
    unsigned = Framer(255, 190).frame(SETPOINT)
    decoded = decode_whole_frame_values(frame + wrong + unsigned, ids, gate.admit)
    assert decoded is not None and len(decoded) == 1  # the wrongly signed and the unsigned refused
    assert decoded[0][1].thrust == pytest.approx(0.5)
    c = gate.counters
    assert (c.signed, c.bad_signatures, c.refused_unsigned) == (1, 1, 1)
    assert decode_whole_frame_values(frame + frame[:5], ids, gate.admit) is None  # cut: pymavlink's
    assert gate.counters.replays == 0  # and nothing of that chunk was judged


# ---- the receiving gate ---------------------------------------------------------------------


def test_the_gate_accepts_good_signatures_and_refuses_the_rest() -> None:
    gate = SigningGate(KEY, accept_unsigned=False, now=lambda: NOW)
    sender = _pymavlink_sender(KEY, NOW)
    first, second = SETPOINT.pack(sender), SETPOINT.pack(sender)
    assert gate.admit(first) and gate.admit(second)
    assert not gate.admit(first)  # a replay
    assert not gate.admit(SETPOINT.pack(_pymavlink_sender(OTHER_KEY, NOW + 10)))  # another key
    assert not gate.admit(Framer(255, 190).frame(SETPOINT))  # unsigned
    assert not gate.admit(SETPOINT.pack(mavlink.MAVLink(None, 255, 190), force_mavlink1=True))
    counters = gate.counters
    assert (counters.signed, counters.replays, counters.bad_signatures, counters.refused_unsigned) == (
        2,
        1,
        1,
        2,
    )


def test_a_radios_own_messages_pass_unsigned_as_on_ardupilot() -> None:
    gate = SigningGate(KEY, accept_unsigned=False, now=lambda: NOW)
    radio = mavlink.MAVLink(None, 51, 68)  # a SiK radio's ids
    status = mavlink.MAVLink_radio_status_message(200, 190, 90, 40, 35, 0, 0)
    assert gate.admit(status.pack(radio)) and gate.admit(status.pack(radio, force_mavlink1=True))
    assert not gate.admit(Framer(51, 68).frame(SETPOINT))
    assert (gate.counters.unsigned, gate.counters.refused_unsigned) == (2, 1)


def test_accepting_unsigned_frames_still_refuses_bad_signatures() -> None:
    gate = SigningGate(KEY, accept_unsigned=True, now=lambda: NOW)
    assert gate.admit(Framer(255, 190).frame(SETPOINT))
    assert not gate.admit(SETPOINT.pack(_pymavlink_sender(OTHER_KEY, NOW)))
    assert (gate.counters.unsigned, gate.counters.bad_signatures) == (1, 1)


def test_a_new_stream_may_be_at_most_a_minute_behind() -> None:
    gate = SigningGate(KEY, accept_unsigned=False, now=lambda: NOW)
    assert not gate.admit(SETPOINT.pack(_pymavlink_sender(KEY, NOW - NEW_STREAM_WINDOW_TICKS - 1, link_id=1)))
    assert gate.admit(SETPOINT.pack(_pymavlink_sender(KEY, NOW - NEW_STREAM_WINDOW_TICKS, link_id=2)))
    assert gate.counters.replays == 1


def test_refusals_are_reported_at_powers_of_ten() -> None:
    gate = SigningGate(KEY, accept_unsigned=False, now=lambda: NOW)
    unsigned = Framer(255, 190).frame(SETPOINT)
    reported = []
    for _ in range(120):
        gate.admit(unsigned)
        reported += gate.refusals_to_report()
    assert reported == [f"{n} unsigned frame(s) refused (signed frames only)" for n in (1, 10, 100)]


# ---- pymavlink's timestamp flaw, and the guard ------------------------------------------------


def _forged(genuine: bytes, timestamp: int) -> bytes:
    """``genuine`` with a timestamp from the future and a made-up signature (no key needed)."""
    return genuine[:-12] + timestamp.to_bytes(6, "little") + bytes(6)


def _pymavlink_receiver() -> Callable[[bytes], bool]:
    receiver = mavlink.MAVLink(None)
    receiver.signing.secret_key = KEY  # as mavutil's setup_signing sets it

    def accepts(frame: bytes) -> bool:
        try:
            receiver.decode(bytearray(frame))
        except mavlink.MAVError:
            return False
        return True

    return accepts


def _gate_receiver() -> Callable[[bytes], bool]:
    return SigningGate(KEY, accept_unsigned=False, now=lambda: NOW).admit


@pytest.mark.parametrize(
    "receiver",
    [
        pytest.param(
            _pymavlink_receiver,
            marks=pytest.mark.xfail(
                strict=True,
                reason="pymavlink 2.4.50's check_signature stores the forged frame's timestamp before "
                "it checks the signature, so the genuine frames after it look like replays",
            ),
            id="plain-pymavlink",
        ),
        pytest.param(_gate_receiver, id="guarded"),
    ],
)
def test_one_forged_future_timestamp_does_not_lock_out_the_genuine_sender(
    receiver: Callable[[], Callable[[bytes], bool]],
) -> None:
    accepts = receiver()
    sender = _pymavlink_sender(KEY, NOW)
    assert accepts(SETPOINT.pack(sender))
    forged = _forged(SETPOINT.pack(_pymavlink_sender(KEY, NOW)), timestamp=(1 << 48) - 1)
    assert not accepts(forged)  # both refuse the forgery itself...
    later = [SETPOINT.pack(sender) for _ in range(5)]
    assert [accepts(frame) for frame in later] == [True] * 5  # ...only the guard keeps the sender
