"""What MAVLink 2 signing costs on the lean paths, unsigned beside signed, in process CPU time.

Run by hand (about a minute): ``python benchmarks/signing_cost.py [--vehicles 16]``.

Prints, each the best of 7 repeats of process CPU time (so that a busy shared machine inflates the
figures less than wall time would):

* ``frame`` / ``frame_fields``: :class:`protocols.mavlink_framing.Framer` framing a
  SET_ATTITUDE_TARGET (the GCS's setpoint) and an ATTITUDE from its fields (the SITL's telemetry);
* ``decode``: :func:`protocols.mavlink_framing.decode_frame` of an ATTITUDE;
* ``setpoint chunk``: :func:`~protocols.mavlink_framing.decode_whole_frame_values` of one
  setpoint, the SITL's lockstep fast path (signed: judged by the gate as well);
* ``gate``: :meth:`protocols.mavlink_signing.SigningGate.admit` of a signed frame;
* ``link read``: :class:`gcs.vehicle.link.VehicleLink` taking one control period's five telemetry
  frames out of its buffer (three decoded, two left raw), the GCS's per-vehicle read;
* ``sitl step``: the simulator's side of one lockstep step for N vehicles over TCP (as
  ``benchmarks/sitl_throughput.py``'s ``step us``), every vehicle signed-only in the signed column.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import socket
import sys
import time
import timeit
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import sitl_throughput

from gcs.vehicle.link import VehicleLink
from protocols import frames
from protocols.mavlink_dialect import mavlink
from protocols.mavlink_framing import Framer, decode_frame, decode_whole_frame_values
from protocols.mavlink_profile import CopterMode
from protocols.mavlink_signing import LinkSigning, Signer, SigningGate, wall_timestamp
from protocols.world import World
from sitl.clock import LockstepPacer
from sitl.core.params import SimParams
from sitl.simulator import Simulator, VehiclePorts

KEY = bytes(range(1, 33))
REPEATS = 7
SETPOINT = mavlink.MAVLink_set_attitude_target_message(20, 2, 1, 7, (1.0, 0.0, 0.0, 0.0), 0, 0, 0, 0.5)
ATTITUDE = mavlink.MAVLink_attitude_message(20, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0)
TELEMETRY = [
    ATTITUDE,
    mavlink.MAVLink_local_position_ned_message(20, 1, 2, 3, 0.1, 0.2, 0.3),
    mavlink.MAVLink_heartbeat_message(2, 3, 4, 5, 6, 3),
    mavlink.MAVLink_servo_output_raw_message(20000, 0, 1500, 1510, 1520, 1530, 0, 0, 0, 0),
    mavlink.MAVLink_attitude_quaternion_message(20, 1, 0, 0, 0, 0, 0, 0),
]
DECODED = {mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 0}


def _best_us(call: Callable[[], object], number: int = 20_000) -> float:
    return min(timeit.repeat(call, number=number, repeat=REPEATS, timer=time.process_time)) / number * 1e6


def _framer(signed: bool, system_id: int = 255, component_id: int = 190) -> Framer:
    return Framer(system_id, component_id, Signer(KEY, 0, wall_timestamp) if signed else None)


def _gate() -> SigningGate:
    return SigningGate(KEY, accept_unsigned=False, now=wall_timestamp)


def frame_us(signed: bool) -> float:
    framer = _framer(signed)
    return _best_us(lambda: framer.frame(SETPOINT))


def frame_fields_us(signed: bool) -> float:
    framer, fields = _framer(signed, 1, 1), (20, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03)
    return _best_us(lambda: framer.frame_fields(mavlink.MAVLink_attitude_message, fields))


def decode_us(signed: bool) -> float:
    frame = _framer(signed, 2, 1).frame(ATTITUDE)
    return _best_us(lambda: decode_frame(frame))


def setpoint_chunk_us(signed: bool) -> float:
    """Each call a fresh frame (a replay would be refused before its fields are read)."""
    framer, ids = _framer(signed), frozenset({SETPOINT.id})
    admit = _gate().admit if signed else None
    best = math.inf
    for _ in range(REPEATS):
        chunks = [framer.frame(SETPOINT) for _ in range(5000)]
        start = time.process_time()
        for chunk in chunks:
            decode_whole_frame_values(chunk, ids, admit)
        best = min(best, (time.process_time() - start) / len(chunks) * 1e6)
    return best


def gate_us(signed: bool) -> float:
    if not signed:
        return math.nan
    framer, gate = _framer(True), _gate()
    best = math.inf
    for _ in range(REPEATS):
        frames_ = [framer.frame(SETPOINT) for _ in range(5000)]
        start = time.process_time()
        for frame in frames_:
            gate.admit(frame)
        best = min(best, (time.process_time() - start) / len(frames_) * 1e6)
    return best


def link_read_us(signed: bool) -> float:
    signing = LinkSigning(KEY, 1) if signed else None
    link = VehicleLink("udpin:127.0.0.1:0", name="vehicle 2", signing=signing)
    framer = _framer(signed, 2, 1)
    best = math.inf
    try:
        for _ in range(REPEATS):
            chunks = [b"".join(framer.frame(m) for m in TELEMETRY) for _ in range(3000)]
            start = time.process_time()
            for chunk in chunks:
                link._pending += chunk
                link._frames(DECODED)
            best = min(best, (time.process_time() - start) / len(chunks) * 1e6)
    finally:
        link.close()
    return best


def sitl_step_us(signed: bool, count: int, periods: int = 200) -> float:
    fleet = sitl_throughput._armed_fleet(count, CopterMode.GUIDED)
    ports = [VehiclePorts(("127.0.0.1", 0)) for _ in range(count)]
    home = frames.GeoPoint(World().home.lat_deg, World().home.lon_deg, World().home.alt_m)
    framer = _framer(signed)
    thrust = SimParams().vehicle.mass_kg * 9.81 / SimParams().vehicle.max_thrust_n
    period_us = sitl_throughput.CONTROL_PERIOD_US
    signing = {i + 1: LinkSigning(KEY, 0, accept_unsigned=False) for i in range(count)} if signed else None
    pacer = LockstepPacer(grace_s=60.0, speedup=math.inf)
    with Simulator(fleet, ports, pacer, period_us, home, signing=signing) as simulator:
        clients = [socket.create_connection(transport.tcp_address) for transport in simulator.transports]
        try:
            for client in clients:
                client.setblocking(False)
            simulator.start()
            elapsed = 0.0
            for k in range(periods):
                t_ms = fleet.time_us // 1000
                for i, client in enumerate(clients):
                    message = mavlink.MAVLink_set_attitude_target_message(
                        t_ms, i + 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, thrust
                    )
                    client.sendall(framer.frame(message))
                start = time.process_time()
                while not simulator.serve_once():
                    pass
                elapsed += time.process_time() - start
                for client in clients:
                    with contextlib.suppress(BlockingIOError):
                        while client.recv(1 << 16):
                            pass
                if k == 0:  # the first step puts the vehicles under offboard control: not timed
                    elapsed = 0.0
            refused = sum(e.signing_counters.refused for e in simulator.endpoints if e.signing_counters)
            assert refused == 0, f"{refused} setpoints refused"
        finally:
            for client in clients:
                client.close()
    return elapsed / (periods - 1) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=16, help="vehicles of the SITL step (default 16)")
    args = parser.parse_args()
    rows: list[tuple[str, Callable[[bool], float]]] = [
        ("frame SET_ATTITUDE_TARGET", frame_us),
        ("frame_fields ATTITUDE", frame_fields_us),
        ("decode ATTITUDE", decode_us),
        ("setpoint chunk (SITL fast path)", setpoint_chunk_us),
        ("gate admit", gate_us),
        ("link read, 5 frames", link_read_us),
        (
            f"sitl step, {args.vehicles} vehicles",
            lambda signed: min(sitl_step_us(signed, args.vehicles) for _ in range(3)),
        ),
    ]
    print(f"{'':34s} {'unsigned':>10s} {'signed':>10s}   (µs, best process CPU)")
    for name, measure in rows:
        print(f"{name:34s} {measure(False):10.2f} {measure(True):10.2f}", flush=True)


if __name__ == "__main__":
    main()
