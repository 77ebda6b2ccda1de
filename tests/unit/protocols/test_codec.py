"""The neighbour-channel codec: round trips, strict rejection, and no crash on any bytes."""

from __future__ import annotations

import contextlib
import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.codec import (
    STATE_SIZE,
    VERSION,
    CodecError,
    FormationEpoch,
    MessageType,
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

REALS = st.floats(allow_nan=False, allow_infinity=False)
VECTORS = st.tuples(REALS, REALS, REALS)
SYSIDS = st.integers(1, 255)
U8 = st.integers(0, 255)
FLAGS = st.sets(st.sampled_from([f for f in StateFlags if f]), max_size=7).map(
    lambda fs: StateFlags(sum(int(f) for f in fs))
)

STATES = st.builds(
    NeighbourState,
    seq=st.integers(0, 2**32 - 1),
    t_us=st.integers(0, 2**64 - 1),
    sysid=SYSIDS,
    pos_enu_m=VECTORS,
    vel_enu_mps=VECTORS,
    acc_enu_mps2=VECTORS,
    euler_rad=VECTORS,
    thrust_n=REALS,
    role=st.sampled_from(Role),
    team=U8,
    formation_epoch=st.integers(0, 2**32 - 1),
    flags=FLAGS,
)

EPOCHS = st.builds(
    FormationEpoch,
    epoch=st.integers(0, 2**32 - 1),
    formation=st.text(max_size=40),
    switch_t_us=st.integers(0, 2**64 - 1),
    team_of=st.dictionaries(SYSIDS, U8, max_size=12),
    leader_of_team=st.dictionaries(U8, SYSIDS, max_size=4),
    offsets_enu_m=st.dictionaries(SYSIDS, VECTORS, max_size=12),
    edges=st.lists(st.tuples(SYSIDS, SYSIDS).filter(lambda e: e[0] != e[1]), max_size=20).map(tuple),
    team_waypoints_enu_m=st.dictionaries(U8, st.lists(VECTORS, max_size=5).map(tuple), max_size=3),
    cause=st.text(max_size=80),
)


def a_state(**changes: object) -> NeighbourState:
    fields: dict[str, object] = {
        "seq": 7,
        "t_us": 120_000,
        "sysid": 2,
        "pos_enu_m": (1.0, 2.0, 10.0),
        "vel_enu_mps": (0.1, 0.2, 0.0),
        "acc_enu_mps2": (0.0, 0.0, 0.3),
        "euler_rad": (0.01, -0.05, 1.57),
        "thrust_n": 2.6,
        "role": Role.FOLLOWER,
        "team": 0,
        "formation_epoch": 1,
        "flags": StateFlags.ARMED | StateFlags.OFFBOARD,
    }
    return NeighbourState(**{**fields, **changes})  # type: ignore[arg-type]


def an_epoch(**changes: object) -> FormationEpoch:
    fields: dict[str, object] = {
        "epoch": 3,
        "formation": "line",
        "switch_t_us": 5_000_000,
        "team_of": {1: 0, 2: 0, 3: 1, 4: 1},
        "leader_of_team": {0: 1, 1: 3},
        "offsets_enu_m": {1: (0, 0, 0), 2: (0, -2, 0), 3: (0, 0, 0), 4: (0, -2, 0)},
        "edges": ((2, 1), (4, 3)),
        "team_waypoints_enu_m": {0: ((40.0, 50.0, 10.0), (50.0, 15.0, 10.0)), 1: ((60.0, 50.0, 10.0),)},
        "cause": "obstacle 0 ahead",
    }
    return FormationEpoch(**{**fields, **changes})  # type: ignore[arg-type]


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(STATES)
def test_state_round_trips_bit_for_bit(state: NeighbourState) -> None:
    payload = encode_state(state)
    assert len(payload) == STATE_SIZE
    assert decode_state(payload) == state


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(EPOCHS)
def test_epoch_round_trips(epoch: FormationEpoch) -> None:
    assert decode_epoch(encode_epoch(epoch)) == epoch


def test_layout_starts_with_version_and_type() -> None:
    assert encode_state(a_state())[:2] == bytes([VERSION, MessageType.STATE])
    assert encode_epoch(an_epoch())[:2] == bytes([VERSION, MessageType.EPOCH])


def test_numpy_vectors_are_accepted_and_normalised() -> None:
    state = a_state(pos_enu_m=np.array([1.0, 2.0, 10.0]), thrust_n=np.float64(2.6))
    assert state == a_state()
    assert type(state.pos_enu_m) is tuple


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(st.binary(max_size=300))
def test_random_bytes_only_ever_raise_codec_error(payload: bytes) -> None:
    for decode in (decode_state, decode_epoch):
        with contextlib.suppress(CodecError):
            decode(payload)


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(STATES, st.data())
def test_corrupted_states_decode_faithfully_or_raise_codec_error(
    state: NeighbourState, data: st.DataObject
) -> None:
    payload = bytearray(encode_state(state))
    index = data.draw(st.integers(0, len(payload) - 1))
    payload[index] = data.draw(st.integers(0, 255))
    try:
        decoded = decode_state(bytes(payload))
    except CodecError:
        return
    assert encode_state(decoded) == bytes(payload)  # what decodes, decodes faithfully


@settings(deadline=None)  # a shared, loaded machine: no per-example deadline
@given(EPOCHS, st.data())
def test_truncated_or_extended_epochs_are_rejected(epoch: FormationEpoch, data: st.DataObject) -> None:
    payload = encode_epoch(epoch)
    cut = data.draw(st.integers(0, len(payload) - 1))
    with pytest.raises(CodecError):
        decode_epoch(payload[:cut])
    with pytest.raises(CodecError, match="more than its sections hold"):
        decode_epoch(payload + b"\x00")


def _with_byte(payload: bytes, index: int, value: int) -> bytes:
    return payload[:index] + bytes([value]) + payload[index + 1 :]


@pytest.mark.parametrize(
    ("payload", "match"),
    [
        (_with_byte(encode_state(a_state()), 0, VERSION + 1), "codec version 2"),
        (_with_byte(encode_state(a_state()), 1, MessageType.EPOCH), "type EPOCH where STATE"),
        (_with_byte(encode_state(a_state()), 1, 99), "type 99"),
        (encode_state(a_state())[:-1], f"expected {STATE_SIZE}"),
        (encode_state(a_state()) + b"\x00", f"expected {STATE_SIZE}"),
        (b"\x01", "header"),
        (b"", "header"),
    ],
)
def test_state_header_and_length_errors_name_the_problem(payload: bytes, match: str) -> None:
    with pytest.raises(CodecError, match=match):
        decode_state(payload)


# Byte offsets inside a state payload: header 2, seq 4, t_us 8, sysid 1, 13 doubles, then enums.
_REALS_AT = 2 + 4 + 8 + 1
_ROLE_AT = _REALS_AT + 13 * 8
_FLAGS_AT = _ROLE_AT + 1 + 1 + 4


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize(
    ("real", "name"), [(0, "pos_enu_m"), (5, "vel_enu_mps"), (11, "euler_rad"), (12, "thrust_n")]
)
def test_non_finite_numbers_are_rejected_by_name(bad: float, real: int, name: str) -> None:
    payload = bytearray(encode_state(a_state()))
    struct.pack_into("<d", payload, _REALS_AT + 8 * real, bad)
    with pytest.raises(CodecError, match=f"{name}.*not a finite number"):
        decode_state(bytes(payload))


def test_unknown_role_and_flag_bits_are_rejected() -> None:
    payload = encode_state(a_state())
    for role in (0, 3, 255):
        with pytest.raises(CodecError, match="role has unknown value"):
            decode_state(_with_byte(payload, _ROLE_AT, role))
    high = bytearray(payload)
    struct.pack_into("<H", high, _FLAGS_AT, 0x8001)
    with pytest.raises(CodecError, match="flags has unknown bits 0x8000"):
        decode_state(bytes(high))


def test_zero_sysid_is_rejected() -> None:
    with pytest.raises(CodecError, match="sysid"):
        decode_state(_with_byte(encode_state(a_state()), 2 + 4 + 8, 0))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"sysid": 256}, "sysid"),
        ({"seq": -1}, "seq"),
        ({"t_us": 1.5}, "t_us"),
        ({"pos_enu_m": (1.0, 2.0)}, "pos_enu_m must be three"),
        ({"vel_enu_mps": (0.0, math.nan, 0.0)}, r"vel_enu_mps\[1\]"),
        ({"thrust_n": "a lot"}, "thrust_n must be a real"),
        ({"role": 7}, "role"),
        ({"team": 300}, "team"),
        ({"flags": 1 << 12}, "flags"),
    ],
)
def test_invalid_states_fail_where_they_are_made(changes: dict, match: str) -> None:
    with pytest.raises(CodecError, match=match):
        a_state(**changes)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"edges": ((2, 2),)}, "self-loop"),
        ({"edges": ((1, 2, 3),)}, "pair"),
        ({"team_of": {0: 1}}, "team_of key"),
        ({"leader_of_team": {0: 0}}, "leader_of_team"),
        ({"offsets_enu_m": {1: (0.0, math.inf, 0.0)}}, "offsets_enu_m"),
        ({"formation": "x" * 256}, "formation is 256 bytes"),
        ({"formation": "\ud800"}, "UTF-8"),
        ({"epoch": 2**32}, "epoch"),
    ],
)
def test_invalid_epochs_fail_where_they_are_made(changes: dict, match: str) -> None:
    with pytest.raises(CodecError, match=match):
        an_epoch(**changes)


def test_epoch_with_a_duplicated_vehicle_is_rejected() -> None:
    payload = encode_epoch(an_epoch(team_of={1: 0, 2: 0}))
    # team_of entries follow the fixed fields, the name and the cause; rewrite vehicle 2 as 1.
    start = 2 + 12 + 1 + len("line") + 2 + len("obstacle 0 ahead") + 1
    assert payload[start : start + 4] == bytes([1, 0, 2, 0])
    with pytest.raises(CodecError, match="team_of lists 1 twice"):
        decode_epoch(payload[: start + 2] + bytes([1, 0]) + payload[start + 4 :])


def test_epoch_with_invalid_utf8_is_rejected() -> None:
    payload = encode_epoch(an_epoch(formation="ab"))
    with pytest.raises(CodecError, match="formation name is not valid UTF-8"):
        decode_epoch(payload[:15] + b"\xff\xfe" + payload[17:])


def test_state_decoded_as_epoch_is_rejected() -> None:
    with pytest.raises(CodecError, match="STATE where EPOCH"):
        decode_epoch(encode_state(a_state()))


def test_standing_positions_round_trip_and_refuse_nonsense() -> None:
    stand = StandingPosition(3, -35.363261, 149.16523, 584.25)
    assert decode_stand(encode_stand(stand)) == stand
    with pytest.raises(CodecError, match="latitude"):
        StandingPosition(3, 91.0, 0.0, 0.0)
    with pytest.raises(CodecError, match="finite"):
        StandingPosition(3, float("nan"), 0.0, 0.0)
    with pytest.raises(CodecError, match="bytes after the header"):
        decode_stand(encode_stand(stand)[:-1])
    with pytest.raises(CodecError, match="STATE where STAND"):
        decode_stand(encode_stand(stand)[:1] + bytes([1]) + encode_stand(stand)[2:])
