"""Lean MAVLink 2 framing and deframing of pymavlink message objects, for the SITL and GCS hot paths.

A 100-vehicle swarm at the default rates sends about 27,000 messages per simulated second, and
pymavlink's ``MAVLink_message.pack`` spends most of its time on per-message Python overhead
(header objects, CRC objects, a byte-by-byte loop stripping trailing zeros). :class:`Framer`
produces the same bytes with the message class's own metadata (wire field order, ``struct``
format, CRC extra) and pymavlink's CRC function, about three times faster. The integration tests
check that both give identical frames for every message the simulator sends.

Incoming, pymavlink's byte-by-byte parser costs about 25 µs per SET_ATTITUDE_TARGET, the one
message every offboard vehicle receives every control period. :func:`decode_frame` decodes one
whole MAVLink 2 frame with a good CRC into the message object pymavlink makes (the GCS link's
handled messages); anything else (a partial frame, a bad CRC, a MAVLink 1 frame) makes it return
None, and the caller hands the bytes to pymavlink, so every edge case keeps
pymavlink's handling. A receiver that only reads the fields (the SITL's setpoints) takes
:func:`decode_frame_values` / :func:`decode_whole_frame_values` instead: the same checks, the field
values without the message objects (about a third of the cost of a decode is making those
objects). The tests check that both give what pymavlink gives.

Signing (:mod:`protocols.mavlink_signing`) goes through the same paths: a :class:`Framer` given a
:class:`~protocols.mavlink_signing.Signer` sets the signed flag and appends the signature, and the
decoders decode a signed frame as they decode an unsigned one, its signature left to the caller's
:class:`~protocols.mavlink_signing.SigningGate` (for whole chunks given as ``admit``). Unsigned
frames cost what they did (one test of a flag more per frame).
"""

from __future__ import annotations

import collections
import inspect
import operator
import struct
from collections.abc import Callable, Sequence
from typing import Any

from protocols.mavlink_dialect import frame_checksum, mavlink
from protocols.mavlink_frames import IFLAG_SIGNED, MAGIC_V2, SIGNATURE_BYTES, checksum_ok
from protocols.mavlink_signing import Signer

_HEADER = struct.Struct("<BBBBBBBHB")
_HEADER_LEN = _HEADER.size
_CRC = struct.Struct("<H")
_ZERO = b"\x00"

PayloadPacker = Callable[[Any], bytes]
FieldsPacker = Callable[[Sequence[Any]], bytes]
FieldsUnpacker = Callable[[bytes], list[Any]]


def _payload_packer(message_class: type) -> PayloadPacker:
    """A function packing a message's fields in wire order with the class's ``struct`` format.

    pymavlink keeps a char array both decoded (``text``) and raw (``_text_raw``); the raw bytes
    are what goes on the wire, as one ``"50s"`` value. Numeric arrays are flattened.
    """
    types = dict(zip(message_class.fieldnames, message_class.fieldtypes, strict=True))
    names = message_class.ordered_fieldnames
    lengths = message_class.array_lengths  # in wire order, like ordered_fieldnames
    attributes = [
        f"_{name}_raw" if types[name] == "char" and length > 0 else name
        for name, length in zip(names, lengths, strict=True)
    ]
    numeric_arrays = [
        length > 0 and types[name] != "char" for name, length in zip(names, lengths, strict=True)
    ]
    get = operator.attrgetter(*attributes)
    pack = message_class.unpacker.pack
    if len(attributes) == 1:
        return lambda message: pack(get(message))
    if not any(numeric_arrays):
        return lambda message: pack(*get(message))

    def pack_with_arrays(message: Any) -> bytes:
        flat: list[Any] = []
        for value, is_array in zip(get(message), numeric_arrays, strict=True):
            if is_array:
                flat.extend(value)
            else:
                flat.append(value)
        return pack(*flat)

    return pack_with_arrays


def _fields_packer(message_class: type) -> FieldsPacker:
    """A function packing a message's fields given in constructor order (see ``Framer.frame_fields``).

    Fields left out at the end take the constructor's defaults (MAVLink 2 extension fields). Char
    arrays are given as raw bytes, as the constructor takes them; numeric arrays are flattened.
    """
    parameters = list(inspect.signature(message_class.__init__).parameters.values())[1:]
    defaults = tuple(p.default for p in parameters)
    names = [p.name for p in parameters]
    types = dict(zip(message_class.fieldnames, message_class.fieldtypes, strict=True))
    wire = [
        (names.index(name), length > 0 and types[name] != "char")
        for name, length in zip(message_class.ordered_fieldnames, message_class.array_lengths, strict=True)
    ]
    pack = message_class.unpacker.pack
    count = len(defaults)
    if len(wire) > 1 and not any(is_array for _, is_array in wire):
        get = operator.itemgetter(*(index for index, _ in wire))

        def pack_scalars(fields: Sequence[Any]) -> bytes:
            return pack(*get(tuple(fields) + defaults[len(fields) :] if len(fields) < count else fields))

        return pack_scalars

    def pack_fields(fields: Sequence[Any]) -> bytes:
        values = tuple(fields) + defaults[len(fields) :] if len(fields) < count else fields
        flat: list[Any] = []
        for index, is_array in wire:
            if is_array:
                flat.extend(values[index])
            else:
                flat.append(values[index])
        return pack(*flat)

    return pack_fields


def _fields_unpacker(message_class: type) -> FieldsUnpacker:
    """A function giving a payload's field values in constructor order, as ``MAVLink.decode`` does.

    The payload is zero-extended to the full length (MAVLink 2 truncates trailing zeros), unpacked
    with the class's ``struct`` format (wire order), arrays regrouped into lists, char arrays cut
    at their first padding zero, and the fields put in the constructor's order.
    """
    unpack = message_class.unpacker.unpack
    size = message_class.unpacker.size
    lengths = message_class.lengths  # in wire order; an array of L values takes L struct slots
    starts = [sum(lengths[:order]) for order in range(len(lengths))]
    spans = [(starts[order], lengths[order]) for order in message_class.orders]  # constructor order

    types = dict(zip(message_class.fieldnames, message_class.fieldtypes, strict=True))
    chars = [i for i, name in enumerate(message_class.fieldnames) if types[name] == "char"]

    def unpack_fields(payload: bytes) -> list[Any]:
        values = unpack(payload + bytes(size - len(payload)))
        fields = [
            values[start] if length == 1 else list(values[start : start + length]) for start, length in spans
        ]
        for i in chars:  # pymavlink ends strings at their first padding zero
            fields[i] = fields[i].rstrip(_ZERO)
        return fields

    return unpack_fields


class _Decoder:
    """What decoding one message type needs, made once per type (the checks read it too)."""

    __slots__ = ("crc_extra", "max_length", "message_class", "unpack_fields", "values_type")

    def __init__(self, message_class: type) -> None:
        self.message_class = message_class
        self.crc_extra: int = message_class.crc_extra
        self.max_length: int = message_class.unpacker.size
        self.unpack_fields = _fields_unpacker(message_class)
        names = list(inspect.signature(message_class.__init__).parameters)[1:]
        self.values_type = collections.namedtuple(f"{message_class.msgname}_values", names)  # type: ignore[misc]


_DECODERS: dict[int, _Decoder] = {}


def _checked_frame(frame: bytes) -> tuple[_Decoder, tuple[int, ...]] | None:
    """The decoder and header fields of a frame :func:`decode_frame` accepts, or None (see there)."""
    if len(frame) < _HEADER_LEN + _CRC.size or frame[0] != MAGIC_V2:
        return None
    header = _HEADER.unpack_from(frame)
    _, length, incompat, _, _, _, _, id_low, id_high = header
    msg_id = id_low | id_high << 16
    decoder = _DECODERS.get(msg_id)
    if decoder is None:
        message_class = mavlink.mavlink_map.get(msg_id)
        if message_class is None:
            return None
        decoder = _DECODERS[msg_id] = _Decoder(message_class)
    if incompat & ~IFLAG_SIGNED or length > decoder.max_length:
        return None
    if len(frame) != _HEADER_LEN + length + _CRC.size + (SIGNATURE_BYTES if incompat else 0):
        return None
    if not checksum_ok(frame, decoder.crc_extra):
        return None
    return decoder, header


def decode_frame(frame: bytes) -> Any | None:
    """One whole MAVLink 2 frame as pymavlink's ``MAVLink.decode`` makes it, or None.

    A signed frame is decoded as it is framed; its signature is not judged here (on a signed link
    the caller's :class:`~protocols.mavlink_signing.SigningGate` judges it), as pymavlink without
    a key does not judge it either.

    None when pymavlink must judge the frame or would refuse it: not MAVLink 2, an incompatibility
    flag other than signed, a length that does not match the header, an unknown message id, a
    payload longer than the message's, or a bad CRC.
    """
    checked = _checked_frame(frame)
    if checked is None:
        return None
    decoder, (_, length, incompat, compat, seq, system_id, component_id, id_low, id_high) = checked
    crc_at = _HEADER_LEN + length
    message = decoder.message_class(*decoder.unpack_fields(frame[_HEADER_LEN:crc_at]))
    message._header = mavlink.MAVLink_header(
        id_low | id_high << 16, incompat, compat, length, seq, system_id, component_id
    )
    message._msgbuf = frame
    message._crc = frame[crc_at] | frame[crc_at + 1] << 8  # little-endian, as it went on the wire
    message._signed = bool(incompat)
    if incompat:
        message._link_id = frame[crc_at + _CRC.size]
    return message


def decode_frame_values(frame: bytes) -> tuple[type, tuple[Any, ...]] | None:
    """The message class and field values of a frame :func:`decode_frame` accepts, or None.

    For a receiver that only reads a message's fields (the SITL's setpoint handler, once per
    vehicle per control period): no message or header object is made. The values are a named
    tuple in the constructor's order whose names are the message's attribute names, holding what
    :func:`decode_frame` passes to the constructor (char arrays as raw bytes, arrays as lists).
    """
    checked = _checked_frame(frame)
    if checked is None:
        return None
    decoder, header = checked
    return decoder.message_class, decoder.values_type._make(
        decoder.unpack_fields(frame[_HEADER_LEN : _HEADER_LEN + header[1]])
    )


def decode_whole_frame_values(
    data: bytes, message_ids: frozenset[int], admit: Callable[[bytes], bool] | None = None
) -> list[tuple[type, tuple[Any, ...]]] | None:
    """The frames of a chunk of whole MAVLink 2 frames with ids in ``message_ids``, as
    :func:`decode_frame_values` gives each: ``(message class, field values)`` in order.

    Args:
        data: the chunk.
        message_ids: the ids the fast path takes.
        admit: on a signed link, its gate (``SigningGate.admit``): frames may then be signed or
            not, and once the whole chunk has decoded, each frame is judged in order and only
            those admitted are returned (judging changes the gate's replay state, so nothing is
            judged of a chunk that goes to pymavlink instead). None: every frame must be unsigned
            (without a key, pymavlink takes the signed ones).

    Returns:
        The frames' classes and values, or None when the chunk holds anything else (a partial
        frame, another id, a frame :func:`decode_frame_values` refuses): the caller then gives it
        to pymavlink's parser.
    """
    judged = admit is not None
    decoded = []
    frames = []
    offset, end = 0, len(data)
    while offset < end:
        if end - offset < _HEADER_LEN + _CRC.size:
            return None
        signed = data[offset + 2] & IFLAG_SIGNED
        if signed and not judged:
            return None
        frame_end = offset + _HEADER_LEN + data[offset + 1] + _CRC.size + (SIGNATURE_BYTES if signed else 0)
        msg_id = data[offset + 7] | data[offset + 8] << 8 | data[offset + 9] << 16
        if msg_id not in message_ids or frame_end > end:
            return None
        frame = data[offset:frame_end]
        one = decode_frame_values(frame)
        if one is None:
            return None
        decoded.append(one)
        if judged:
            frames.append(frame)
        offset = frame_end
    if admit is not None:
        return [one for one, frame in zip(decoded, frames, strict=True) if admit(frame)]
    return decoded


class Framer:
    """Frames messages from one sender (system and component id), numbering them in sequence.

    Args:
        system_id: the sender's MAVLink system id.
        component_id: the sender's component id.
        signer: signs every frame (its link id and key); None sends them unsigned.
    """

    def __init__(self, system_id: int, component_id: int, signer: Signer | None = None) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.seq = 0
        self._incompat = 0 if signer is None else IFLAG_SIGNED
        self._sign = None if signer is None else signer.sign
        self._packers: dict[type, PayloadPacker] = {}
        self._fields_packers: dict[type, FieldsPacker] = {}

    def frame(self, message: Any) -> bytes:
        """The MAVLink 2 frame of ``message`` (a pymavlink message object), with the next sequence."""
        message_class = type(message)
        packer = self._packers.get(message_class)
        if packer is None:
            packer = self._packers[message_class] = _payload_packer(message_class)
        return self._frame_payload(message_class, packer(message))

    def frame_fields(self, message_class: type, fields: Sequence[Any]) -> bytes:
        """The frame ``message_class(*fields).pack`` would give, without making the message object.

        ``fields`` are in the constructor's order; trailing extension fields may be left out.
        """
        packer = self._fields_packers.get(message_class)
        if packer is None:
            packer = self._fields_packers[message_class] = _fields_packer(message_class)
        return self._frame_payload(message_class, packer(fields))

    def _frame_payload(self, message_class: type, full_payload: bytes) -> bytes:
        # MAVLink 2 truncates trailing zero bytes of the payload, keeping at least one byte.
        payload = full_payload.rstrip(_ZERO) or _ZERO
        msg_id = message_class.id
        header = _HEADER.pack(
            MAGIC_V2,
            len(payload),
            self._incompat,
            0,
            self.seq,
            self.system_id,
            self.component_id,
            msg_id & 0xFFFF,
            msg_id >> 16,
        )
        self.seq = (self.seq + 1) & 0xFF
        body = header[1:] + payload
        frame = header + payload + _CRC.pack(frame_checksum(body, message_class.crc_extra))
        return frame if self._sign is None else self._sign(frame)
