"""MAVLink 2 signing: the secret key from a file, the signing timestamp, signing a frame, and the
receiving side's signature and replay checks, kept apart from pymavlink's.

A signed MAVLink 2 frame has the ``IFLAG_SIGNED`` incompat flag and 13 bytes after its checksum:
the sender's link id (1 byte), a timestamp (6 bytes, little-endian, in 10 µs units since
2015-01-01 00:00 UTC) and the first 6 bytes of SHA-256(secret key + the frame up to and with the
timestamp). A receiver accepts a signed frame when the signature matches and its timestamp is
newer than the last one accepted from the same stream, a stream being (link id, system id,
component id); a stream it has not heard from is accepted unless its timestamp is more than a
minute behind the receiver's own (the MAVLink specification, as the C library and pymavlink
implement it).

Why not pymavlink's check: ``MAVLink.check_signature`` (pymavlink 2.4.50) stores a frame's
timestamp as its stream's latest *before* it compares the signature, so one forged frame with a
timestamp in the future, from anyone, makes every genuine frame of that stream after it look like
a replay until real time catches up with the forgery (for a forged stamp of 2^48 − 1, about 89
years). :class:`SigningGate` advances a stream's timestamp only for a frame whose signature is
good; a forged frame changes nothing but a counter. The GCS link and the built-in SITL both
judge frames with it and never set a key on a pymavlink parser.

The key file (:func:`load_key`) is a regular file readable by its owner only (as ssh demands of a
private key), of one of three forms: exactly 32 bytes of binary, the raw key (``head -c 32
/dev/urandom > key``); 64 hexadecimal digits (whitespace around them ignored); or one line of
text, a passphrase whose SHA-256 is the key, as MAVProxy's ``signing setup PASSPHRASE`` derives it
(``hashlib.sha256(passphrase.encode()).digest()``), so a vehicle set up with MAVProxy takes the
same passphrase in a file. A 32-byte file of printable text is a passphrase; random bytes are
practically never all printable (a chance of about 1e-14).

No sockets, no pymavlink; the one clock read is :func:`wall_timestamp`, which signers and gates
are given as their clock (tests give them fixed ones).
"""

from __future__ import annotations

import hashlib
import os
import re
import stat
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from protocols.errors import UserError

KEY_BYTES = 32
SIGNATURE_BYTES = 13
"""Link id, timestamp and signature after a signed frame's checksum."""
IFLAG_SIGNED = 0x01
SIGNING_EPOCH_UNIX_S = 1_420_070_400
"""2015-01-01 00:00:00 UTC, the zero of signing timestamps."""
TICKS_PER_S = 100_000
"""Signing timestamps count 10 µs ticks."""
NEW_STREAM_WINDOW_TICKS = 60 * TICKS_PER_S
"""A stream not heard from before may be this far behind the receiver's timestamp (one minute)."""
MAX_TIMESTAMP = (1 << 48) - 1
RADIO_MESSAGE_IDS = frozenset({109, 166})
"""RADIO_STATUS and RADIO: accepted unsigned even on a signed-only link, as ArduPilot and MAVProxy
accept them, since telemetry radios (SiK) insert them and cannot sign; nothing acts on them."""
MAX_KEY_FILE_BYTES = 4096

_MAGIC_V2 = 0xFD
_SIGNATURE_LEN = 6
_STAMP = struct.Struct("<Q")
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")

TimestampClock = Callable[[], int]
"""The current signing timestamp of the wall clock, in ticks (see :func:`signing_timestamp`)."""


def signing_timestamp(unix_s: float) -> int:
    """The signing timestamp of a wall-clock time: 10 µs ticks since 2015-01-01 UTC (0 before)."""
    return int((max(unix_s, SIGNING_EPOCH_UNIX_S) - SIGNING_EPOCH_UNIX_S) * TICKS_PER_S)


def wall_timestamp() -> int:
    """The wall clock as a signing timestamp: signing runs on real time, also in lockstep runs."""
    return signing_timestamp(time.time())


def passphrase_key(passphrase: str) -> bytes:
    """The key MAVProxy's ``signing setup PASSPHRASE`` sets: SHA-256 of the passphrase's UTF-8."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def parse_key(data: bytes, source: str) -> bytes:
    """The 32-byte key in a key file's contents (the forms are in the module docstring).

    Raises:
        UserError: the contents are none of the three forms, or the key is all zeros (which
            SETUP_SIGNING takes as "disable signing"); the message names ``source``.
    """
    text = _text_of(data)
    if text is None:
        if len(data) != KEY_BYTES:
            raise UserError(
                f"{source}: holds {len(data)} bytes of binary; a signing key file holds exactly "
                f"{KEY_BYTES} raw bytes, 64 hex digits or a one-line passphrase."
            )
        key = data
    elif _HEX_KEY.fullmatch(text.strip()):
        key = bytes.fromhex(text.strip())
    else:
        passphrase = text.removesuffix("\n").removesuffix("\r")
        if not passphrase.strip():
            raise UserError(f"{source}: is empty; write a passphrase, 64 hex digits or 32 raw bytes into it.")
        if "\n" in passphrase or "\r" in passphrase:
            raise UserError(f"{source}: holds more than one line; a passphrase is one line of text.")
        key = passphrase_key(passphrase)
    if not any(key):
        raise UserError(f"{source}: the key is all zeros, which SETUP_SIGNING takes as 'no signing'.")
    return key


def _text_of(data: bytes) -> str | None:
    """``data`` as text when it is printable UTF-8 (line endings and tabs allowed), else None."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return None
    if any(not (c.isprintable() or c in "\t\r\n") for c in text):
        return None
    return text


def load_key(path: str | Path) -> bytes:
    """The signing key in the file at ``path``.

    The file must be a regular file (a FIFO or device would block or never end), at most
    :data:`MAX_KEY_FILE_BYTES`, and neither readable nor writable by group or others.

    Raises:
        UserError: one line naming the file and what to do: missing, unreadable, not a regular
            file, too open, too large, or contents that are not a key (:func:`parse_key`).
    """
    source = f"signing key file {path}"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except OSError as error:
        raise UserError(f"{source}: cannot open it ({error.strerror}).") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise UserError(f"{source}: is not a regular file; give the path of the key file.")
        if info.st_mode & 0o077:
            raise UserError(
                f"{source}: is open to other users (mode {stat.S_IMODE(info.st_mode):04o}); "
                f"make it private with: chmod 600 {path}"
            )
        if info.st_size > MAX_KEY_FILE_BYTES:
            raise UserError(f"{source}: is {info.st_size} bytes, too large for a key (at most 4 KiB).")
        try:
            data = os.read(fd, MAX_KEY_FILE_BYTES + 1)
        except OSError as error:
            raise UserError(f"{source}: cannot read it ({error.strerror}).") from None
    finally:
        os.close(fd)
    return parse_key(data, source)


@dataclass(frozen=True)
class LinkSigning:
    """How one MAVLink link signs and what it accepts.

    Attributes:
        key: the 32-byte secret key.
        link_id: the link id our signed frames carry (0..255; one per link of a sender).
        accept_unsigned: also accept unsigned frames (and MAVLink 1); a signed frame must still
            carry a good signature and a fresh timestamp. False is signed-only.
    """

    key: bytes
    link_id: int = 0
    accept_unsigned: bool = False

    def __post_init__(self) -> None:
        if len(self.key) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes, not {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise ValueError(f"a link id is 0..255, not {self.link_id}")

    def __repr__(self) -> str:  # never print the key
        return f"LinkSigning(link_id={self.link_id}, accept_unsigned={self.accept_unsigned})"


class Signer:
    """Signs the frames of one sender on one link, each with a fresh timestamp.

    The timestamp is the wall clock's, or one tick past the last frame's when frames come faster
    than one per 10 µs (the specification: strictly increasing per link, never behind real time
    for long, so that a receiver that reconnects takes it as a new stream within its minute).

    Args:
        key: the secret key.
        link_id: the link id the frames carry.
        now: the wall clock's signing timestamp.
    """

    def __init__(self, key: bytes, link_id: int, now: TimestampClock) -> None:
        self._hash = hashlib.sha256(key)
        self._link_id = bytes((link_id,))
        self._now = now
        self.timestamp = 0
        """The last timestamp used (0 before the first frame)."""

    def sign(self, frame: bytes) -> bytes:
        """``frame`` (a whole MAVLink 2 frame whose header has the signed flag) with its signature."""
        self.timestamp = max(self.timestamp + 1, self._now())
        signed = frame + self._link_id + _STAMP.pack(self.timestamp)[:6]
        digest = self._hash.copy()
        digest.update(signed)
        return signed + digest.digest()[:_SIGNATURE_LEN]


@dataclass
class SigningCounters:
    """What a :class:`SigningGate` accepted and refused, frame by frame.

    Attributes:
        signed: signed frames accepted (good signature, fresh timestamp).
        unsigned: unsigned frames (and MAVLink 1) accepted because the link accepts them, or
            because they come from a radio (:data:`RADIO_MESSAGE_IDS`).
        refused_unsigned: unsigned frames refused on a signed-only link.
        bad_signatures: signed frames whose signature does not match (a wrong key, a forgery).
        replays: well-signed frames whose timestamp is not newer than their stream's last (or, for
            a new stream, more than a minute old).
    """

    signed: int = 0
    unsigned: int = 0
    refused_unsigned: int = 0
    bad_signatures: int = 0
    replays: int = 0

    @property
    def refused(self) -> int:
        """Every frame refused."""
        return self.refused_unsigned + self.bad_signatures + self.replays


_REFUSALS = (
    ("refused_unsigned", "unsigned frame(s) refused (signed frames only)"),
    ("bad_signatures", "frame(s) with a bad signature refused (a wrong key or a forgery)"),
    ("replays", "signed frame(s) with a stale timestamp refused (replayed)"),
)


def _message_id(frame: bytes) -> int:
    """The message id of a whole MAVLink 1 or 2 frame."""
    if frame[0] == _MAGIC_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


class SigningGate:
    """The receiving side of a signed link: which whole frames to accept (module docstring).

    Args:
        key: the secret key.
        accept_unsigned: accept unsigned frames too (see :class:`LinkSigning`).
        now: the wall clock's signing timestamp; the receiver's own timestamp, against which a new
            stream is judged, is the later of it and the newest timestamp accepted.
    """

    def __init__(self, key: bytes, *, accept_unsigned: bool, now: TimestampClock) -> None:
        self._key = hashlib.sha256(key)
        self._accept_unsigned = accept_unsigned
        self._now = now
        self._streams: dict[tuple[int, int, int], int] = {}  # (link id, sysid, compid) -> timestamp
        self._newest = 0
        self.counters = SigningCounters()
        self._next_report = dict.fromkeys((kind for kind, _ in _REFUSALS), 1)

    def refusals_to_report(self) -> list[str]:
        """A line for each kind of refusal whose count reached 1, 10, 100, ... since the last call.

        What a receiver tells its operator: the first refusal of each kind at once, then ever
        more rarely, so that a flood of forgeries cannot flood the report.
        """
        lines = []
        for kind, what in _REFUSALS:
            count = getattr(self.counters, kind)
            if count >= self._next_report[kind]:
                while self._next_report[kind] <= count:
                    self._next_report[kind] *= 10
                lines.append(f"{count} {what}")
        return lines

    def admit(self, frame: bytes) -> bool:
        """Whether to accept a whole frame (MAVLink 1 or 2, its CRC already checked); counted.

        Only a frame with a good signature and a fresh timestamp advances its stream.
        """
        counters = self.counters
        if frame[0] != _MAGIC_V2 or not frame[2] & IFLAG_SIGNED:
            if self._accept_unsigned or _message_id(frame) in RADIO_MESSAGE_IDS:
                counters.unsigned += 1
                return True
            counters.refused_unsigned += 1
            return False
        if len(frame) < SIGNATURE_BYTES + 12:
            counters.bad_signatures += 1
            return False
        digest = self._key.copy()
        digest.update(frame[:-_SIGNATURE_LEN])
        if digest.digest()[:_SIGNATURE_LEN] != frame[-_SIGNATURE_LEN:]:
            counters.bad_signatures += 1
            return False
        timestamp = _STAMP.unpack(frame[-12:-6] + b"\x00\x00")[0]
        stream = (frame[-13], frame[5], frame[6])
        last = self._streams.get(stream)
        if last is None:
            if timestamp + NEW_STREAM_WINDOW_TICKS < max(self._now(), self._newest):
                counters.replays += 1
                return False
        elif timestamp <= last:
            counters.replays += 1
            return False
        self._streams[stream] = timestamp
        self._newest = max(self._newest, timestamp)
        counters.signed += 1
        return True
