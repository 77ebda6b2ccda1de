"""Seeded mutations of a MAVLink frame for the fuzz tests: flipped bits, cut tails, wrong magic or
length bytes, trailing garbage — what a noisy radio or an attacker puts on a link."""

from __future__ import annotations

import random


def mutate_frame(frame: bytes, rng: random.Random) -> bytes:
    """One mutation of ``frame``, chosen and placed by ``rng``."""
    data = bytearray(frame)
    kind = rng.randrange(4)
    if kind == 0:
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    elif kind == 1:
        del data[rng.randrange(1, len(data)) :]
    elif kind == 2:
        data[rng.randrange(len(data))] = rng.choice([0xFD, 0xFE, 0x01, 0xFF])  # magic, flags, lengths
    else:
        data += rng.randbytes(rng.randint(1, 40))
    return bytes(data)
