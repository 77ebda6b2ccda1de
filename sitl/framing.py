"""Lean MAVLink 2 framing of pymavlink message objects, for the simulator's telemetry stream.

A 100-vehicle swarm at the default rates sends about 27,000 messages per simulated second, and
pymavlink's ``MAVLink_message.pack`` spends most of its time on per-message Python overhead
(header objects, CRC objects, a byte-by-byte loop stripping trailing zeros). :class:`Framer`
produces the same bytes with the message class's own metadata (wire field order, ``struct``
format, CRC extra) and pymavlink's CRC function, about three times faster. The integration tests
check that both give identical frames for every message the simulator sends.

Unsigned MAVLink 2 only: the SITL does not sign its frames.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Callable
from typing import Any

from protocols.mavlink_dialect import mavlink

_MAGIC_V2 = 0xFD
_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_ZERO = b"\x00"

PayloadPacker = Callable[[Any], bytes]


def _crc16_portable(data: bytes) -> int:
    return int(mavlink.x25crc(data).crc)


def _crc16_fast(data: bytes) -> int:
    return int(mavlink.mcrf4xx(data, 0xFFFF))


# CRC-16/MCRF4XX as MAVLink uses it: pymavlink's C version (fastcrc) when it has one.
_crc16 = _crc16_fast if getattr(mavlink, "mcrf4xx", None) is not None else _crc16_portable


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


class Framer:
    """Frames messages from one sender (system and component id), numbering them in sequence.

    Args:
        system_id: the sender's MAVLink system id.
        component_id: the sender's component id.
    """

    def __init__(self, system_id: int, component_id: int) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.seq = 0
        self._packers: dict[type, PayloadPacker] = {}

    def frame(self, message: Any) -> bytes:
        """The MAVLink 2 frame of ``message`` (a pymavlink message object), with the next sequence."""
        message_class = type(message)
        packer = self._packers.get(message_class)
        if packer is None:
            packer = self._packers[message_class] = _payload_packer(message_class)
        # MAVLink 2 truncates trailing zero bytes of the payload, keeping at least one byte.
        payload = packer(message).rstrip(_ZERO) or _ZERO
        msg_id = message_class.id
        header = _HEADER.pack(
            _MAGIC_V2,
            len(payload),
            0,
            0,
            self.seq,
            self.system_id,
            self.component_id,
            msg_id & 0xFFFF,
            msg_id >> 16,
        )
        self.seq = (self.seq + 1) & 0xFF
        body = header[1:] + payload
        crc = _crc16(body + bytes((message_class.crc_extra,)))
        return header + payload + _CRC.pack(crc)
