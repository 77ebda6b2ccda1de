"""A seeded fuzz of the neighbour-payload codec: whatever arrives, decoding raises only CodecError.

Beyond test_codec.py's hypothesis properties, a fixed volume of mutations of genuine payloads
(bit flips, truncations, extensions, splices of one type into another, random bytes), so that the
count is known and every run covers the same ground: 3 × 20,000 payloads in about a second here.
"""

from __future__ import annotations

import random
from collections.abc import Callable

import pytest

from protocols.codec import (
    CodecError,
    FormationEpoch,
    NeighbourState,
    Role,
    StandingPosition,
    StateFlags,
    decode_epoch,
    decode_stand,
    decode_state,
    encode_epoch,
    encode_stand,
    encode_state,
)

CASES_PER_DECODER = 20_000
_STATE = encode_state(
    NeighbourState(
        7,
        120_000,
        2,
        (1.0, 2.0, 10.0),
        (0.1, 0.2, 0.0),
        (0.0, 0.0, 0.3),
        (0.01, -0.05, 1.57),
        2.6,
        Role.FOLLOWER,
        0,
        1,
        StateFlags.ARMED | StateFlags.OFFBOARD,
    )
)
_EPOCH = encode_epoch(
    FormationEpoch(
        3,
        "line",
        5_000_000,
        {1: 0, 2: 0, 3: 1, 4: 1},
        {0: 1, 1: 3},
        {1: (0, 0, 0), 2: (0, -2, 0), 3: (0, 0, 0), 4: (0, -2, 0)},
        ((2, 1), (4, 3)),
        {0: ((40.0, 50.0, 10.0),), 1: ((60.0, 50.0, 10.0),)},
        "obstacle 0 ahead",
    )
)


_STAND = encode_stand(StandingPosition(1, 43.5453, 1.3675, 160.0))


def _mutations(genuine: list[bytes], rng: random.Random) -> bytes:
    """One hostile payload derived from the genuine ones."""
    base = bytearray(rng.choice(genuine))
    kind = rng.randrange(6)
    if kind == 0:  # flip bits
        for _ in range(rng.randint(1, 8)):
            base[rng.randrange(len(base))] ^= 1 << rng.randrange(8)
    elif kind == 1:  # truncate
        del base[rng.randrange(len(base)) :]
    elif kind == 2:  # extend
        base += rng.randbytes(rng.randint(1, 64))
    elif kind == 3:  # splice two payloads
        other = rng.choice(genuine)
        cut = rng.randrange(len(base))
        base = base[:cut] + other[rng.randrange(len(other)) :]
    elif kind == 4:  # overwrite a run with extreme bytes
        start = rng.randrange(len(base))
        base[start : start + 8] = rng.choice([b"\xff" * 8, b"\x00" * 8, b"\x7f\xf0" + b"\x00" * 6])
    else:  # random bytes of a plausible length
        base = bytearray(rng.randbytes(rng.randint(0, 2 * len(base))))
    return bytes(base)


@pytest.mark.parametrize(
    "decode", [decode_state, decode_epoch, decode_stand], ids=["state", "epoch", "stand"]
)
def test_mutated_payloads_decode_or_raise_only_codec_error(decode: Callable[[bytes], object]) -> None:
    rng = random.Random(12)
    genuine = [_STATE, _EPOCH, _STAND]
    refused = 0
    for _ in range(CASES_PER_DECODER):
        try:
            decode(_mutations(genuine, rng))
        except CodecError:
            refused += 1
    assert refused > CASES_PER_DECODER // 2  # most mutations are caught, none escapes as another error
