"""A seeded fuzz of the SITL's MAVLink input over real sockets: the process serves every vehicle on.

Three kinds of input go to vehicle 1 of two, over TCP and UDP, from a fixed seed (the counts are
the module's constants): random bytes; mutations of well-formed frames (bit flips, truncations,
splices); and well-formed but hostile frames of every message the vehicle handles, with random
values in every field (NaN, infinities, extremes, random ids, names and payloads), as MAVLink 2
and MAVLink 1. Afterwards both vehicles must answer, every vehicle's telemetry must still flow,
and no handler or telemetry fault may have been counted (the fixture fails on a handler fault).
"""

from __future__ import annotations

import math
import random
import socket
from typing import Any

import pytest

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import PARAM_MASS_KG
from tests.integration.sitl.conftest import LOCALHOST, read_param, tcp_client, udp_listener, wait_for
from tests.support.frame_mutation import mutate_frame

pytestmark = pytest.mark.integration

RANDOM_CHUNKS = 300
MUTATED_FRAMES = 1_500
HOSTILE_FRAMES = 1_500
_SEED = 12
_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 3.4e38, 1e-45, 1.0, -1.0, 65535.0, 2.0**31]
_INTS = [0, 1, 255, 65535, 2**31 - 1, 2**32 - 1]


def _float(rng: random.Random) -> float:
    return rng.choice(_FLOATS) if rng.random() < 0.6 else rng.uniform(-1e6, 1e6)


def _hostile(rng: random.Random) -> Any:
    """A well-formed message of a type the vehicle handles, with random field values."""
    target = rng.choice([0, 1, 1, 1, 2, 255])
    kind = rng.randrange(8)
    if kind == 0:
        command = rng.choice([*range(0, 600, 7), 11, 20, 21, 22, 176, 400, 511, 512, 519, 520, 410, 65535])
        return mavlink.MAVLink_command_long_message(
            target, 1, command, rng.randrange(256), *(_float(rng) for _ in range(7))
        )
    if kind == 1:
        return mavlink.MAVLink_command_int_message(
            target, 1, rng.randrange(20), rng.choice([176, 400, 511, 512, 520, 21, rng.randrange(65536)]),
            0, 0, *(_float(rng) for _ in range(4)), rng.randrange(-(2**31), 2**31),
            rng.randrange(-(2**31), 2**31), _float(rng),
        )  # fmt: skip
    if kind == 2:
        return mavlink.MAVLink_set_mode_message(target, rng.randrange(256), rng.choice(_INTS))
    if kind == 3:
        q = [_float(rng) for _ in range(4)] if rng.random() < 0.5 else [1.0, 0.0, 0.0, 0.0]
        return mavlink.MAVLink_set_attitude_target_message(
            rng.choice(_INTS), target, 1, rng.randrange(256), q, *(_float(rng) for _ in range(4))
        )
    if kind == 4:
        return mavlink.MAVLink_request_data_stream_message(
            target, 1, rng.randrange(256), rng.randrange(65536), rng.randrange(2)
        )
    if kind == 5:
        name = rng.choice([PARAM_MASS_KG, "VEH_JX", "ATT_K1", "AP_OUTER_HZ", "FS_SP_TIMEOUT", "SIM_STEP_US"])
        name = name if rng.random() < 0.7 else "".join(chr(rng.randrange(32, 127)) for _ in range(16))
        return mavlink.MAVLink_param_set_message(
            target, 1, name.encode("ascii"), _float(rng), rng.randrange(256)
        )
    if kind == 6:
        return mavlink.MAVLink_param_request_read_message(
            target, 1, b"VEH_MASS_KG", rng.choice([-1, 0, 5, 41, 42, 43, 1000, 32767])
        )
    return mavlink.MAVLink_file_transfer_protocol_message(
        rng.randrange(256), target, 1, list(rng.randbytes(251))
    )


def _frame(message: Any, rng: random.Random, mavlink1: bool = False) -> bytes:
    sender = mavlink.MAVLink(None, rng.choice([255, 1, 2, 200]), rng.choice([190, 1, 0]))
    if mavlink1:
        sender.WIRE_PROTOCOL_VERSION = "1.0"
    return bytes(message.pack(sender, force_mavlink1=mavlink1))


def test_fuzzed_input_over_tcp_and_udp_stops_no_vehicle(sitl_factory: Any) -> None:
    target, target_port = udp_listener()
    running = sitl_factory(2, udp_targets={0: target_port}, speedup=5.0)
    running.close_with(target)
    links = [tcp_client(running, index) for index in range(2)]
    wait_for(target, "HEARTBEAT")
    vehicle_udp = target.last_address or next(iter(target.clients))
    rng = random.Random(_SEED)
    attacker = socket.create_connection((LOCALHOST, running.tcp_port(0)), timeout=5.0)
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    chunks: list[bytes] = [rng.randbytes(rng.randint(1, 600)) for _ in range(RANDOM_CHUNKS)]
    chunks += [mutate_frame(_frame(_hostile(rng), rng), rng) for _ in range(MUTATED_FRAMES)]
    chunks += [_frame(_hostile(rng), rng, mavlink1=rng.random() < 0.2) for _ in range(HOSTILE_FRAMES)]
    rng.shuffle(chunks)
    for index, chunk in enumerate(chunks):
        if index % 2:
            udp.sendto(chunk, vehicle_udp)
        else:
            attacker.sendall(chunk)
        if index % 200 == 0:  # let the simulator keep up; read what the attacker is sent
            attacker.setblocking(False)
            try:
                while attacker.recv(65536):
                    pass
            except BlockingIOError:
                pass
            attacker.setblocking(True)
    for index, link in enumerate(links):
        assert read_param(link, index + 1, PARAM_MASS_KG) > 0.0
        wait_for(link, "LOCAL_POSITION_NED")
    wait_for(target, "LOCAL_POSITION_NED")
    assert running.serving()
    counters = running.counters(0)
    # Random bytes before a frame on the TCP stream take it down with them; the rest are handled.
    assert counters.messages > HOSTILE_FRAMES // 4
    assert counters.bad_frames + counters.unknown_messages > 0
    assert all(e.counters.publish_faults == 0 for e in running.sim.endpoints)
    attacker.close()
    udp.close()
    target.close()
    for link in links:
        link.close()
