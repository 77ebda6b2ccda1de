"""MAVLink frames read without pymavlink's per-byte parser: their sizes, their checksums, and the
frames of a tlog exactly as pymavlink's tlog reader returns them.

pymavlink parses a stream byte by byte and makes a message object of every frame (about 20 µs a
frame here). Readers that need only a few message types (the GCS link, the tlog reader) frame the
bytes themselves with :func:`frame_size`, judge a frame with :func:`checksum_ok`, and decode only
what they use (:func:`wire_dtype`, :meth:`TlogFrames.fields`).

A tlog is a sequence of records: an 8-byte big-endian timestamp in microseconds, then one MAVLink
frame (see :mod:`gcs.results.logs`). :func:`read_tlog_frames` returns the good frames of chosen message
types in the order, and with the contents, that ``mavutil.mavlink_connection(path).recv_msg()``
(pymavlink 2.4's ``mavmmaplog``) returns them, damaged logs included. pymavlink reads a record's
stamp, then as many bytes as its parser asks for; garbage becomes BAD_DATA up to the next start
marker, a frame with a bad checksum becomes BAD_DATA whole, and after a BAD_DATA a stamp more than
three days away from the last good one makes it slide forward a byte at a time to a plausible
stamp. Before reading, ``mavmmaplog`` indexes the file, decoding the first record of every message
type with the same parser, and leaves that parser's state behind.

A log of whole records (the last one may be cut short) whose stamps lie within three days of each
other is judged in bulk: pymavlink reads it record by record and nothing carries over from one
record to the next. Any other log goes through :class:`_TlogReader`, a byte-exact model of
pymavlink's reading, index pass included (about 5 times faster than pymavlink, 4 times slower than
the bulk path). The one difference from pymavlink: where its index pass meets the first record of
a type cut short by the end of the file, pymavlink raises AttributeError; here the index pass
ends before that record, which the reading pass then drops as pymavlink's does.
"""

from __future__ import annotations

import re
import struct
from array import array
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocols.mavlink_dialect import frame_checksum, mavlink
from protocols.mavlink_signing import IFLAG_SIGNED, SIGNATURE_BYTES

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
HEADER_V1 = 6  # magic, len, seq, sysid, compid, msgid
HEADER_V2 = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)
CRC_BYTES = 2
TLOG_STAMP_BYTES = 8

_MAX_PAYLOAD_BYTES = 255
_STAMP = struct.Struct(">Q")
_RESYNC_WINDOW_S = 3 * 24 * 60 * 60  # a stamp this far from the last good one is not trusted
_MARKERS = (bytes([MAGIC_V2]), bytes([MAGIC_V1]))
_MAVLINK_MAP = mavlink.mavlink_map


def frame_size(magic: int, payload_length: int, incompat_flags: int = 0) -> int:
    """Bytes of a whole frame (start marker to checksum, and the signature if signed).

    Args:
        magic: the frame's first byte, :data:`MAGIC_V1` or :data:`MAGIC_V2`.
        payload_length: its second byte.
        incompat_flags: its third byte (MAVLink 2 only; a MAVLink 1 frame's is its sequence number,
            which does not count).
    """
    if magic == MAGIC_V1:
        return HEADER_V1 + payload_length + CRC_BYTES
    signature = SIGNATURE_BYTES if incompat_flags & IFLAG_SIGNED else 0
    return HEADER_V2 + payload_length + CRC_BYTES + signature


def checksum_ok(frame: bytes, crc_extra: int) -> bool:
    """Whether a whole frame (MAVLink 1 or 2, signed or not) carries the checksum of its contents.

    The checksum covers the frame from its length byte to the end of the payload, then the message's
    CRC_EXTRA (``protocols.mavlink_dialect.frame_checksum``); a signature after it is not covered.
    """
    signed = frame[0] == MAGIC_V2 and frame[2] & IFLAG_SIGNED
    crc_end = len(frame) - (SIGNATURE_BYTES if signed else 0)
    return (
        frame_checksum(frame[1 : crc_end - CRC_BYTES], crc_extra)
        == frame[crc_end - 2] | frame[crc_end - 1] << 8
    )


@dataclass(frozen=True)
class TlogFrames:
    """Good frames of a tlog, in log order: a frame is ``data[start : start + size]``.

    Attributes:
        data: the file's bytes, followed by copies of the frames pymavlink assembled from bytes that
            are not contiguous in the file (only in damaged logs), then 255 zero bytes (so that a
            payload read at its message's full length never runs past the end).
        start: where each frame starts in ``data``, shape (K,).
        size: each frame's length in bytes, signature included, (K,).
        header: its header length, :data:`HEADER_V1` or :data:`HEADER_V2`, (K,).
        payload: the payload bytes it carries (its length byte; MAVLink 2 drops trailing zeros), (K,).
        msg_id: its message id, (K,).
        src_system: its sender's system id, (K,).
    """

    data: bytes
    start: NDArray[np.int64]
    size: NDArray[np.int64]
    header: NDArray[np.int64]
    payload: NDArray[np.int64]
    msg_id: NDArray[np.int64]
    src_system: NDArray[np.int64]

    def fields(self, rows: NDArray[np.int64], message_class: type) -> np.ndarray:
        """The fields of frames ``rows`` (all of ``message_class``) as a structured array, (R,).

        Each payload is zero-extended to the message's full length (MAVLink 2 drops trailing zeros;
        a MAVLink 1 frame lacks the extension fields) or cut to it, and read in wire order, as
        pymavlink's ``MAVLink.decode`` unpacks it: field names and types of :func:`wire_dtype`.
        """
        dtype = wire_dtype(message_class)
        windows = np.lib.stride_tricks.sliding_window_view(np.frombuffer(self.data, np.uint8), dtype.itemsize)
        payloads = windows[self.start[rows] + self.header[rows]]  # (R, itemsize), what follows included
        payloads[np.arange(dtype.itemsize) >= self.payload[rows][:, None]] = 0
        return payloads.view(dtype).reshape(len(rows))


_NUMPY_OF_STRUCT = {
    "B": "u1",
    "b": "i1",
    "H": "<u2",
    "h": "<i2",
    "I": "<u4",
    "i": "<i4",
    "Q": "<u8",
    "q": "<i8",
}
_NUMPY_OF_STRUCT |= {"f": "<f4", "d": "<f8", "c": "S1"}
_STRUCT_ITEM = re.compile(r"(\d*)([a-zA-Z])")


def wire_dtype(message_class: type) -> np.dtype:
    """A numpy structured dtype of a pymavlink message class's payload, in wire order.

    Read from the class (``ordered_fieldnames`` and its ``struct`` format): numeric arrays are
    sub-arrays, char arrays ``S<n>`` (numpy drops their trailing NULs, as pymavlink does).
    """
    items = _STRUCT_ITEM.findall(message_class.unpacker.format.lstrip("<"))
    fields: list[tuple[str, str] | tuple[str, str, tuple[int]]] = []
    for name, (count, code) in zip(message_class.ordered_fieldnames, items, strict=True):
        if code == "s":
            fields.append((name, f"S{count or 1}"))
        elif count:
            fields.append((name, _NUMPY_OF_STRUCT[code], (int(count),)))
        else:
            fields.append((name, _NUMPY_OF_STRUCT[code]))
    return np.dtype(fields)


def read_tlog_frames(data: bytes, message_ids: Collection[int]) -> TlogFrames:
    """The good frames with an id in ``message_ids`` in tlog ``data``, as pymavlink reads them.

    "Good" is what pymavlink returns as a message (neither BAD_DATA nor an unknown id): a MAVLink 1
    or 2 frame of a known message with a correct checksum; signatures are not checked (a log reader
    has no key), frames with undefined incompat flags are bad.
    """
    wanted = frozenset(i for i in message_ids if i in _MAVLINK_MAP)
    clean = _clean_log_frames(data, wanted)
    return clean if clean is not None else _TlogReader(data, wanted).frames()


def _clean_log_frames(data: bytes, message_ids: frozenset[int]) -> TlogFrames | None:
    """The frames of a log that pymavlink reads record by record; None for any other log.

    Such a log is whole records end to end (no garbage), perhaps with the last one cut short; no
    MAVLink 1 frame shorter than pymavlink's first read after a MAVLink 2 one (12 bytes); all stamps
    within pymavlink's resynchronisation window of each other. pymavlink then reads each record's
    stamp and exactly its frame, never resynchronises, and gets nothing from a last record cut
    short, so a bad frame costs only itself and the index pass leaves nothing behind that matters:
    only the wanted frames need judging.
    """
    n = len(data)
    records = array("q")  # where each record starts
    pos = 0
    try:  # walk the records by the lengths their headers give; what they hold is checked below
        while pos < n:
            records.append(pos)
            pos += TLOG_STAMP_BYTES + frame_size(data[pos + 8], data[pos + 9], data[pos + 10])
    except IndexError:  # the last record ends within its frame's header
        pos = n + 1
    whole_end, cut_stamp = n, False  # where the whole records end; whether a cut one has its stamp
    if pos > n:  # the last record is cut short: pymavlink reads nothing from it if it starts a frame
        whole_end = records.pop()
        cut_frame_at = whole_end + TLOG_STAMP_BYTES
        if cut_frame_at < n and data[cut_frame_at] not in (MAGIC_V1, MAGIC_V2):
            return None
        cut_stamp = cut_frame_at <= n
    byte = np.frombuffer(data, dtype=np.uint8)
    record_at = np.frombuffer(records, dtype=np.int64)
    start = record_at + TLOG_STAMP_BYTES
    size = np.append(record_at[1:], whole_end) - start  # as the walk found them
    stamp_at = np.append(record_at, whole_end) if cut_stamp else record_at
    magic, length = byte[start].astype(np.int64), byte[start + 1].astype(np.int64)
    v2 = magic == MAGIC_V2
    if not np.all(v2 | (magic == MAGIC_V1)) or np.any(~v2 & (length < HEADER_V2 - HEADER_V1)):
        return None
    stamps_us = np.zeros(len(stamp_at), dtype=np.uint64)
    for k in range(TLOG_STAMP_BYTES):  # big-endian
        stamps_us = stamps_us << np.uint64(8) | byte[stamp_at + k]
    if stamps_us.size and int(stamps_us.max()) - int(stamps_us.min()) > (_RESYNC_WINDOW_S - 1) * 1_000_000:
        return None

    def head(k: int) -> NDArray[np.int64]:  # byte k of every frame's header (every frame has 12 or more)
        return byte[start + k].astype(np.int64)

    flags = np.where(v2, head(2), 0)
    msg_id = np.where(v2, head(7) | head(8) << 8 | head(9) << 16, head(5))
    sysid = np.where(v2, head(5), head(3))
    header = np.where(v2, HEADER_V2, HEADER_V1)
    keep = np.flatnonzero(np.isin(msg_id, list(message_ids)) & (flags & ~IFLAG_SIGNED == 0))
    crc_extra = np.zeros(len(keep), dtype=np.int64)
    for wanted in message_ids:
        crc_extra[msg_id[keep] == wanted] = _MAVLINK_MAP[wanted].crc_extra
    first, end = start[keep].tolist(), (start + size)[keep].tolist()
    good = keep[
        [checksum_ok(data[a:b], extra) for a, b, extra in zip(first, end, crc_extra.tolist(), strict=True)]
    ]
    return _frames_from(data, np.stack([start, size, header, msg_id, sysid], axis=1)[good])


def _frames_from(data: bytes, found: list[tuple[int, int, int, int, int]] | NDArray[np.int64]) -> TlogFrames:
    """:class:`TlogFrames` from rows of (start, size, header, msg_id, src_system)."""
    columns = np.asarray(found, dtype=np.int64).reshape(len(found), 5)
    start = columns[:, 0]
    return TlogFrames(
        data=data + bytes(_MAX_PAYLOAD_BYTES),
        start=start,
        size=columns[:, 1],
        header=columns[:, 2],
        payload=np.frombuffer(data, dtype=np.uint8)[start + 1].astype(np.int64),
        msg_id=columns[:, 3],
        src_system=columns[:, 4],
    )


class _TlogReader:
    """pymavlink's tlog reading (``mavfile.recv_msg`` over ``mavlogfile``) as a state machine.

    State, named after pymavlink's: the file position; the parser's buffer of unparsed bytes and
    ``expected_length``; where the current record stamp was read and where the stamp of the last
    message that was not BAD_DATA was; whether the last message was BAD_DATA.
    """

    def __init__(self, data: bytes, message_ids: frozenset[int]) -> None:
        self.data = data
        self.message_ids = message_ids
        self.pos = 0
        self.buf = bytearray()
        self.expected = HEADER_V1 + CRC_BYTES
        self.stamp_at = 0
        self.good_stamp_at: int | None = None
        self.last_bad = False
        self.extra = bytearray()  # frames assembled from non-contiguous bytes
        self.found: list[tuple[int, int, int, int, int]] = []  # start, size, header, msg_id, sysid

    def frames(self) -> TlogFrames:
        """Index the file as ``mavmmaplog`` does, then read it from the start."""
        if self.data:
            self._index_pass()
            self.pos = 0
            self.found.clear()
            self.extra.clear()
        self._read_pass()
        return _frames_from(self.data + bytes(self.extra), self.found)

    def _index_pass(self) -> None:
        """``mavmmaplog.init_arrays``: walk the records and read the first of each known type.

        Only the parser state it leaves behind matters; a type whose first message has an instance
        field ends the pass at a record of that type cut short by the end of the file.
        """
        data, n = self.data, len(self.data)
        seen: set[int] = set()
        instanced: set[int] = set()
        ofs = 0
        while ofs + TLOG_STAMP_BYTES + HEADER_V1 < n:
            frame_at = ofs + TLOG_STAMP_BYTES
            marker, payload_length = data[frame_at], data[frame_at + 1]
            if marker == MAGIC_V1:
                msg_id, payload_at = data[frame_at + 5], frame_at + HEADER_V1
            elif marker == MAGIC_V2:
                if frame_at + HEADER_V2 > n:
                    break
                msg_id = data[frame_at + 7] | data[frame_at + 8] << 8 | data[frame_at + 9] << 16
                payload_at = frame_at + HEADER_V2
            else:
                ofs += 1
                continue
            record = TLOG_STAMP_BYTES + frame_size(marker, payload_length, data[frame_at + 2])
            if msg_id not in seen:
                if msg_id not in _MAVLINK_MAP:
                    ofs += record
                    continue
                seen.add(msg_id)
                before = (bytes(self.buf), self.expected, self.stamp_at, self.good_stamp_at, self.last_bad)
                self.pos = ofs
                outcome = self._recv()
                if outcome is None:  # pymavlink raises AttributeError: end the pass before this read
                    self.buf[:] = before[0]
                    self.expected, self.stamp_at, self.good_stamp_at, self.last_bad = before[1:]
                    return
                if outcome >= 0 and _MAVLINK_MAP[outcome].instance_field is not None:
                    instanced.add(msg_id)
            if msg_id in instanced and payload_at + payload_length > n:
                break
            ofs += record

    def _read_pass(self) -> None:
        """Read every record from the start (``recv_msg`` until it returns None)."""
        while self._recv() is not None:
            pass

    def _recv(self) -> int | None:
        """One ``recv_msg``: None at the end, else the id of the message returned, or
        :data:`_BAD_DATA` or :data:`_UNKNOWN`.

        A good frame with a wanted id is recorded in :attr:`found` (copied to :attr:`extra`).
        """
        self._read_stamp()
        data = self.data
        while True:
            need = max(self.expected - len(self.buf), 1)
            chunk = data[self.pos : self.pos + need]
            self.pos += len(chunk)
            self.buf += chunk
            outcome = self._parse()
            if outcome is not None:
                self.last_bad = outcome == _BAD_DATA
                if not self.last_bad:
                    self.good_stamp_at = self.stamp_at
                return outcome
            if not chunk:
                return None

    def _read_stamp(self) -> None:
        """``mavlogfile.pre_message``: read the record stamp, and after BAD_DATA maybe resynchronise."""
        data, n, pos = self.data, len(self.data), self.pos
        if pos + TLOG_STAMP_BYTES > n:
            self.pos = n  # a short read: the stamp stays what it was
            return
        self.pos = pos + TLOG_STAMP_BYTES
        if self.last_bad and self.good_stamp_at is not None:
            last = _stamp_s(data, self.good_stamp_at)
            # scan_timestamp: slide the 8-byte window forward until its stamp is plausible.
            while abs(_stamp_s(data, pos) - last) > _RESYNC_WINDOW_S and self.pos < n:
                pos += 1
                self.pos += 1
        self.stamp_at = pos

    def _parse(self) -> int | None:
        """pymavlink's ``parse_char`` on the buffer (robust parsing): as :meth:`_recv`; None: more bytes."""
        buf = self.buf
        if not buf:
            return None
        magic = buf[0]
        if magic not in (MAGIC_V1, MAGIC_V2):
            starts = [k for k in (buf.find(marker, 1) for marker in _MARKERS) if k >= 0]
            del buf[: min(starts) if starts else len(buf)]
            self.expected = HEADER_V1 + CRC_BYTES
            return _BAD_DATA
        header = HEADER_V2 if magic == MAGIC_V2 else HEADER_V1
        if len(buf) >= 3:
            self.expected = frame_size(magic, buf[1], buf[2])
        if len(buf) < self.expected:
            return None
        frame = bytes(buf[: self.expected])
        del buf[: self.expected]
        self.expected = header + CRC_BYTES
        return self._judge(frame, header)

    def _judge(self, frame: bytes, header: int) -> int:
        """``MAVLink.decode`` of a whole frame without a signing key: as :meth:`_recv`."""
        if header == HEADER_V2:
            if frame[2] & ~IFLAG_SIGNED:
                return _BAD_DATA
            msg_id, sysid = frame[7] | frame[8] << 8 | frame[9] << 16, frame[5]
        else:
            msg_id, sysid = frame[5], frame[3]
        message_type = _MAVLINK_MAP.get(msg_id)
        if message_type is None:
            return _UNKNOWN
        if not checksum_ok(frame, message_type.crc_extra):
            return _BAD_DATA
        if msg_id in self.message_ids:
            self.found.append((len(self.data) + len(self.extra), len(frame), header, msg_id, sysid))
            self.extra += frame
        return msg_id


_UNKNOWN = -1  # a frame of a message id the dialect does not define (pymavlink's MAVLink_unknown)
_BAD_DATA = -2  # garbage, a bad checksum or undefined incompat flags (pymavlink's MAVLink_bad_data)


def _stamp_s(data: bytes, at: int) -> float:
    """The record stamp at ``at`` in seconds, as pymavlink computes it."""
    return _STAMP.unpack_from(data, at)[0] * 1.0e-6
