"""A seeded fuzz of the GCS's vehicle link over a real TCP socket: hostile telemetry is dropped and
counted, the link, router and view work on, and the genuine stream is followed to its last sample.

A scripted vehicle (system id 2) streams its genuine LOCAL_POSITION_NED and ATTITUDE, one pair a
20 ms step along a smooth climb, to a real :class:`gcs.vehicle.link.VehicleLink` with its router,
its view (:class:`gcs.vehicle.view.VehicleView`) and its tlog writer, as an agent has them. Between
the genuine frames, from a fixed seed (the counts are the module's constants), come: random bytes;
mutations of genuine frames (bit flips, truncations, start markers, splices); frames of random
message ids with random payloads and valid checksums, as MAVLink 2 and MAVLink 1; well-formed
telemetry with hostile values (NaN, infinities, 1e30 m, 1e9 m/s, angles of 1e9 rad, latitudes
beyond the poles); the vehicle's telemetry spoofed from other system ids and from another
component; samples replayed from the past; forged stamps from the future; positions that jump.
All of it goes out in chunks split at random points, so frames straddle reads. After every chunk
the GCS side reads what has come; nothing may raise, and the view's state must stay finite,
inside the plausible box and below the speed bound. A clean tail of genuine steps follows: the
view must be on the genuine stream at its last sample, and every kind of hostility must have been
counted where it was dropped.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from gcs.core.plausibility import MAX_SPEED_MPS, REBOOT_SAMPLES, Bounds
from gcs.results.logs import TlogWriter
from gcs.vehicle.link import VehicleLink
from gcs.vehicle.router import Router
from gcs.vehicle.view import VehicleView
from protocols.mavlink_dialect import frame_checksum, mavlink
from tests.integration.gcs.fake_vehicle import FakeVehicle
from tests.support.frame_mutation import mutate_frame

pytestmark = pytest.mark.integration

SYSID = 2
STEPS = 3_000  # genuine 20 ms steps with hostile traffic between them
CLEAN_TAIL_STEPS = 3 * REBOOT_SAMPLES
HOSTILE_PER_STEP = 3  # on average
_SEED = 20261221
_BOUNDS = Bounds((-120.0, -120.0, -100.0), (120.0, 130.0, 125.0))  # the paper's S1 fence, widened
_FLOATS = [math.nan, math.inf, -math.inf, 1e30, -1e30, 3.4e38, -3.4e38, 1e9, 0.0, -0.0]
_KINDS = (
    "random bytes",
    "mutated",
    "random payload",
    "hostile values",
    "other system",
    "other component",
    "replayed",
    "future stamp",
    "jump",
)
_GENUINE = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=1)


def _genuine(step: int) -> tuple[int, tuple[float, float, float], list[bytes]]:
    """The vehicle's own step: its stamp, its ENU position and its two frames."""
    t_ms = 1_000 + 20 * step
    east, north, up = 0.01 * step, 0.5 * math.sin(step / 200.0), min(0.02 * step, 10.0)
    frames = [
        bytes(
            mavlink.MAVLink_local_position_ned_message(t_ms, north, east, -up, 0.0, 0.5, 0.0).pack(_GENUINE)
        ),
        bytes(mavlink.MAVLink_attitude_message(t_ms, 0.01, -0.02, 0.3, 0.0, 0.0, 0.0).pack(_GENUINE)),
    ]
    return t_ms, (east, north, up), frames


def _packed(message: Any, sysid: int = SYSID, component: int = 1) -> bytes:
    return bytes(message.pack(mavlink.MAVLink(None, srcSystem=sysid, srcComponent=component)))


def _raw_frame(rng: random.Random, mavlink1: bool) -> bytes:
    """A frame of a random known message id with a random payload and a valid checksum."""
    msg_id = rng.choice(list(mavlink.mavlink_map))
    if mavlink1 and msg_id > 255:
        msg_id = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    payload = rng.randbytes(rng.randint(1, 80 if mavlink1 else 255))
    crc_extra = mavlink.mavlink_map[msg_id].crc_extra
    sysid = rng.choice([SYSID, SYSID, 7])
    if mavlink1:
        body = bytes([len(payload), rng.randrange(256), sysid, 1, msg_id]) + payload
        return bytes([0xFE]) + body + frame_checksum(body, crc_extra).to_bytes(2, "little")
    body = bytes([len(payload), 0, 0, rng.randrange(256), sysid, 1]) + msg_id.to_bytes(3, "little") + payload
    return bytes([0xFD]) + body + frame_checksum(body, crc_extra).to_bytes(2, "little")


def _value(rng: random.Random) -> float:
    return rng.choice(_FLOATS)


def _hostile(kind: str, rng: random.Random, step: int) -> bytes:
    """One hostile item between the genuine frames of ``step``."""
    t_ms, (east, north, up), frames = _genuine(step)
    if kind == "random bytes":
        return rng.randbytes(rng.randint(1, 300))
    if kind == "mutated":
        return mutate_frame(rng.choice(frames), rng)
    if kind == "random payload":
        return _raw_frame(rng, mavlink1=rng.random() < 0.3)
    if kind == "hostile values":
        which = rng.randrange(3)
        if which == 0:
            fields = [north, east, -up, 0.0, 0.0, 0.0]
            for index in rng.sample(range(6), rng.randint(1, 3)):
                fields[index] = _value(rng)
            return _packed(mavlink.MAVLink_local_position_ned_message(t_ms, *fields))
        if which == 1:
            angles = [_value(rng) for _ in range(3)]
            return _packed(mavlink.MAVLink_attitude_message(t_ms, *angles, 0.0, 0.0, 0.0))
        lat = rng.choice([2**31 - 1, -(2**31), 91 * 10**7])
        return _packed(mavlink.MAVLink_global_position_int_message(t_ms, lat, 0, 10**8, 0, 0, 0, 0, 0))
    if kind in ("other system", "other component"):
        message = mavlink.MAVLink_local_position_ned_message(t_ms, 50.0, 50.0, -5.0, 0.0, 0.0, 0.0)
        if kind == "other system":
            return _packed(message, sysid=rng.choice([1, 3, 7, 255]))
        return _packed(message, component=rng.choice([0, 154, 191]))
    if kind == "replayed":
        return _packed(
            mavlink.MAVLink_local_position_ned_message(
                max(t_ms - rng.randint(20, 5_000), 0), north, east, -up, 0, 0, 0
            )
        )
    if kind == "future stamp":
        return _packed(
            mavlink.MAVLink_local_position_ned_message(t_ms + 10**6, north, east, -up, 0.0, 0.0, 0.0)
        )
    return _packed(mavlink.MAVLink_local_position_ned_message(t_ms, north + 60.0, east, -up, 0.0, 0.0, 0.0))


def _split(data: bytes, rng: random.Random) -> list[bytes]:
    cuts = sorted(rng.sample(range(1, len(data)), min(rng.randint(0, 3), len(data) - 1)))
    return [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True)]


class _Gcs:
    """The GCS side of one vehicle, as an agent holds it: link, tlog, router and view."""

    def __init__(self, connection: str, tlog: Path, clock_us: Callable[[], int] | None) -> None:
        self.log = TlogWriter(tlog)
        self.link = VehicleLink(connection, name=f"vehicle {SYSID}", sink=self.log.write)
        self.router = Router(self.link, SYSID)
        self.view = VehicleView(self.router, clock_us, bounds=_BOUNDS)
        self.view.anchor((0.0, 0.0, 0.0))

    def drain(self) -> None:
        """Read and dispatch what has come (loopback has it in the socket once sent), and hold the
        view to what can be true."""
        while self.router.pump(0.0):
            view = self.view
            state = view.pos_enu + view.vel_enu + view.euler
            assert all(math.isfinite(v) for v in state), state
            assert _BOUNDS.contains(view.pos_enu), view.pos_enu
            assert math.hypot(*view.vel_enu) <= MAX_SPEED_MPS

    def close(self) -> None:
        self.link.close()
        self.log.close()


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_hostile_telemetry_is_dropped_and_counted_and_the_genuine_stream_followed(
    tmp_path: Path, clock: str
) -> None:
    """In lockstep the stamps are the swarm clock; in real time the view maps them with the
    arrival times of a swarm clock (here one that moves a step per step, as the vehicle's does)."""
    rng = random.Random(_SEED)
    vehicle = FakeVehicle(sysid=SYSID)
    now_us = [0]
    gcs = _Gcs(
        vehicle.connection, tmp_path / "vehicle-2.tlog", None if clock == "lockstep" else lambda: now_us[0]
    )
    vehicle.wait_connected()
    sent = dict.fromkeys(_KINDS, 0)
    started = time.monotonic()
    try:
        for step in range(STEPS + CLEAN_TAIL_STEPS):
            t_ms, _, frames = _genuine(step)
            now_us[0] = t_ms * 1000 + 7_000_000  # the swarm clock, 7 s ahead of the vehicle's
            items = list(frames)
            if step < STEPS:
                for _ in range(rng.randint(0, 2 * HOSTILE_PER_STEP)):
                    kind = rng.choice(_KINDS)
                    sent[kind] += 1
                    items.insert(rng.randrange(len(items) + 1), _hostile(kind, rng, step))
            elif step == STEPS:
                items.insert(0, bytes(300))  # zeros: complete any bogus frame still waiting for bytes
            for chunk in _split(b"".join(items), rng):
                vehicle.send_raw(chunk)
            gcs.drain()
        last_t_ms, last_pos, _ = _genuine(STEPS + CLEAN_TAIL_STEPS - 1)
        deadline = time.monotonic() + 5.0
        while gcs.view.stamp_ms != last_t_ms and time.monotonic() < deadline:
            gcs.drain()
        elapsed_s = time.monotonic() - started
        view, drops = gcs.view, gcs.view.drops
        taken = view.samples / (STEPS + CLEAN_TAIL_STEPS)
        print(f"{clock}: sent {sent}; bad frames {gcs.link.bad_frames}; view drops {dict(drops)}")
        print(f"genuine taken {taken:.0%}")
        print(
            f"{gcs.link.messages_received} frames received, {view.reboots} clock restarts, {elapsed_s:.1f} s"
        )
        assert view.stamp_ms == last_t_ms and view.implausible is None
        assert view.pos_enu == pytest.approx(last_pos, abs=1e-6)
        assert not gcs.link.closed and gcs.log.error is None
        assert elapsed_s < 20.0
        # Every hostility was counted where it was dropped (lost inside garbage, some never arrive).
        assert gcs.link.bad_frames >= sent["random bytes"] // 2
        assert drops["foreign system"] >= sent["other system"] // 2
        assert drops["foreign component"] >= sent["other component"] // 2
        # A jump stamped behind a forged future stamp's clock is refused as backwards: both are drops.
        assert drops["backwards"] + drops["jump"] >= (sent["replayed"] + sent["jump"]) // 2
        assert drops["jump"] > 0
        assert drops["non-finite"] > 0 and drops["out of bounds"] > 0
        assert drops["attitude"] > 0 and drops["bad coordinates"] > 0
        if clock == "lockstep":  # a future stamp is taken, then undone by the genuine stream
            assert view.reboots >= 1 and drops["ahead"] == 0
        else:  # a future stamp runs ahead of its arrival: refused at once, the genuine stream kept
            assert view.reboots == 0 and drops["ahead"] >= sent["future stamp"] // 2
            assert taken > 0.85  # the rest were lost inside garbage (a bogus length swallows them)
        assert gcs.log.count >= gcs.view.samples
    finally:
        gcs.close()
        vehicle.close()
