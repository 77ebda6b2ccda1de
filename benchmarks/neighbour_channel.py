"""Benchmark of the neighbour channel beside raw zenoh, between two processes, in one run.

Measures (run by hand: ``python benchmarks/neighbour_channel.py [--round-trips N] [--flood M]``):

* codec: encode and decode rates of a NeighbourState and of a FormationEpoch (in this process);
* round-trip latency p50/p99: this process publishes step k and waits for the echo process's
  step k, as a lockstep agent does (``publish_state`` + ``wait_for_step``), against raw zenoh
  with the same 127-byte payload, the same BLOCK + express publishers and blocking FIFO
  subscribers on both sides, and against raw zenoh that also builds, encodes and decodes a
  NeighbourState each way (``raw_codec``: what any Python user of the payload pays, so the
  difference to the channel is the adapter's own cost);
* throughput: states per second from this process to the other (BLOCK, so nothing is lost), for
  the channel and for raw zenoh.

Raw and channel blocks are interleaved (several rounds) so that load from other work on the
machine falls on both alike. Target: channel p50 latency within 1.25x of raw zenoh.
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import subprocess
import sys
import threading
import time

import zenoh

from gcs.agents.neighbours import ChannelConfig, NeighbourChannel
from protocols.codec import (
    FormationEpoch,
    NeighbourState,
    Role,
    StateFlags,
    decode_epoch,
    decode_state,
    encode_epoch,
    encode_state,
)

SWARM = "bench"
PING, PONG, FLOOD = "bench/raw/ping", "bench/raw/pong", "bench/raw/flood"
PARENT_ALIVE, CHILD_ALIVE = "bench/raw/alive/parent", "bench/raw/alive/child"
WAIT_S = 30.0
STEP_US = 20_000
FLAGS = StateFlags.ARMED | StateFlags.OFFBOARD | StateFlags.AIRBORNE


def state(sysid: int, t_us: int) -> NeighbourState:
    """A representative state of vehicle ``sysid`` at step ``t_us``."""
    return NeighbourState(
        seq=t_us & 0xFFFF_FFFF,
        t_us=t_us,
        sysid=sysid,
        pos_enu_m=(1.5, -2.25, 10.0),
        vel_enu_mps=(0.5, 0.25, 0.0),
        acc_enu_mps2=(0.01, -0.02, 0.1),
        euler_rad=(0.01, -0.05, 1.57),
        thrust_n=2.6,
        role=Role.FOLLOWER,
        team=0,
        formation_epoch=1,
        flags=FLAGS,
    )


def an_epoch() -> FormationEpoch:
    """A formation epoch of a diamond of four vehicles with two waypoints."""
    return FormationEpoch(
        epoch=1,
        formation="diamond",
        switch_t_us=1_000_000,
        team_of={1: 0, 2: 0, 3: 0, 4: 0},
        leader_of_team={0: 1},
        offsets_enu_m={1: (0, 0, 0), 2: (-2, -2, 0), 3: (0, -4, 0), 4: (2, -2, 0)},
        edges=((2, 1), (3, 2), (4, 3), (2, 4)),
        team_waypoints_enu_m={0: ((0.0, 0.0, 10.0), (0.0, 10.0, 10.0))},
        cause="start",
    )


def rate_per_s(function, argument, count: int) -> float:
    """Calls per second of ``function(argument)`` over ``count`` calls."""
    start = time.perf_counter()
    for _ in range(count):
        function(argument)
    return count / (time.perf_counter() - start)


def free_endpoint() -> str:
    """A zenoh TCP endpoint on a free loopback port."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def raw_config(listen: list[str], connect: list[str]) -> zenoh.Config:
    """A private peer-mode zenoh configuration with explicit endpoints."""
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps(listen))
    config.insert_json5("connect/endpoints", json.dumps(connect))
    return config


def publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A publisher with the channel's own QoS (BLOCK + express), so the comparison is fair."""
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK, express=True)


def wait_token(session: zenoh.Session, key: str) -> zenoh.Subscriber:
    """Block until the liveliness token ``key`` exists (its owner's subscriptions are then known)."""
    seen = threading.Event()
    subscriber = session.liveliness().declare_subscriber(key, lambda _s: seen.set(), history=True)
    if not seen.wait(WAIT_S):
        raise SystemExit(f"no liveliness token {key} within {WAIT_S} s")
    return subscriber


def child(raw_endpoint: str, channel_endpoint: str) -> int:
    """The echo process: answers round trips and counts floods, as told on stdin."""
    flood_count = [0]
    flood_target = [0]
    flood_done = threading.Event()

    def on_flood(_sample: zenoh.Sample) -> None:
        flood_count[0] += 1
        if flood_count[0] == flood_target[0]:
            flood_done.set()

    with zenoh.open(raw_config([], [raw_endpoint])) as session:
        ping = session.declare_subscriber(PING)
        flood = session.declare_subscriber(FLOOD, on_flood)
        pong = publisher(session, PONG)
        token = session.liveliness().declare_token(CHILD_ALIVE)
        parent_seen = wait_token(session, PARENT_ALIVE)
        channel = NeighbourChannel(SWARM, 2, [1], ChannelConfig(connect=[channel_endpoint]))
        if channel.wait_for_presence([1], WAIT_S):
            raise SystemExit("the benchmark's channel never appeared")
        print("ready", flush=True)
        for line in sys.stdin:
            op, *numbers = line.split()
            values = [int(n) for n in numbers]
            if op == "raw":
                for _ in range(values[0]):
                    pong.put(ping.recv().payload)
            elif op == "codec":
                count, start = values
                for t_us in range(start, start + STEP_US * count, STEP_US):
                    decode_state(ping.recv().payload.to_bytes())
                    pong.put(encode_state(state(2, t_us)))
            elif op == "chan":
                count, start = values
                for t_us in range(start, start + STEP_US * count, STEP_US):
                    channel.wait_for_step(t_us, WAIT_S)
                    channel.publish_state(state(2, t_us))
            elif op == "flood_raw":
                flood_count[0], flood_target[0] = 0, values[0]
                flood_done.clear()
                flood_done.wait(WAIT_S * 10)
                pong.put(b"done")
            elif op == "flood_chan":
                last = values[0]
                channel.wait_for_step(last, WAIT_S * 10)
                channel.publish_state(state(2, last))
            elif op == "quit":
                break
        channel.close()
        for entity in (ping, flood, pong, token, parent_seen):
            entity.undeclare()
    return 0


def percentile(samples: list[float], fraction: float) -> float:
    """The ``fraction`` quantile of ``samples`` (nearest rank)."""
    ordered = sorted(samples)
    return ordered[min(len(ordered) - 1, round(fraction * (len(ordered) - 1)))]


def main() -> int:
    """Run the benchmark and print its figures (and JSON with ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--round-trips", type=int, default=4000, help="round trips per transport")
    parser.add_argument("--rounds", type=int, default=4, help="interleaved raw/channel blocks")
    parser.add_argument("--flood", type=int, default=20000, help="states sent in the throughput test")
    parser.add_argument("--json", action="store_true", help="also print the figures as JSON")
    parser.add_argument("--child", nargs=2, metavar=("RAW", "CHANNEL"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return child(*args.child)

    figures: dict[str, float] = {}
    sample_state, sample_epoch = state(1, 20_000), an_epoch()
    state_bytes, epoch_bytes = encode_state(sample_state), encode_epoch(sample_epoch)
    figures["encode_state_per_s"] = rate_per_s(encode_state, sample_state, 100_000)
    figures["decode_state_per_s"] = rate_per_s(decode_state, state_bytes, 100_000)
    figures["encode_epoch_per_s"] = rate_per_s(encode_epoch, sample_epoch, 20_000)
    figures["decode_epoch_per_s"] = rate_per_s(decode_epoch, epoch_bytes, 20_000)

    raw_endpoint, channel_endpoint = free_endpoint(), free_endpoint()
    with zenoh.open(raw_config([raw_endpoint], [])) as session:
        pong = session.declare_subscriber(PONG)
        ping = publisher(session, PING)
        flood = publisher(session, FLOOD)
        token = session.liveliness().declare_token(PARENT_ALIVE)
        channel = NeighbourChannel(SWARM, 1, [2], ChannelConfig(listen=[channel_endpoint]))
        echo = subprocess.Popen(
            [sys.executable, __file__, "--child", raw_endpoint, channel_endpoint],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert echo.stdin is not None and echo.stdout is not None
        child_seen = wait_token(session, CHILD_ALIVE)
        if echo.stdout.readline().strip() != "ready":
            raise SystemExit("the echo process did not start")

        def tell(command: str) -> None:
            echo.stdin.write(command + "\n")
            echo.stdin.flush()

        raw_us: list[float] = []
        codec_us: list[float] = []
        channel_us: list[float] = []
        per_round = max(1, args.round_trips // args.rounds)
        t_us = 0
        for _ in range(args.rounds):
            tell(f"raw {per_round}")
            for _ in range(per_round):
                start = time.perf_counter_ns()
                ping.put(state_bytes)
                pong.recv()
                raw_us.append((time.perf_counter_ns() - start) / 1000)
            tell(f"codec {per_round} {t_us + STEP_US}")
            for _ in range(per_round):
                t_us += STEP_US
                start = time.perf_counter_ns()
                ping.put(encode_state(state(1, t_us)))
                decode_state(pong.recv().payload.to_bytes())
                codec_us.append((time.perf_counter_ns() - start) / 1000)
            tell(f"chan {per_round} {t_us + STEP_US}")
            for _ in range(per_round):
                t_us += STEP_US
                start = time.perf_counter_ns()
                channel.publish_state(state(1, t_us))
                channel.wait_for_step(t_us, WAIT_S)
                channel_us.append((time.perf_counter_ns() - start) / 1000)

        tell(f"flood_raw {args.flood}")
        start = time.perf_counter()
        for _ in range(args.flood):
            flood.put(state_bytes)
        pong.recv()
        figures["raw_throughput_per_s"] = args.flood / (time.perf_counter() - start)

        first = t_us + STEP_US
        last = first + STEP_US * (args.flood - 1)
        tell(f"flood_chan {last}")
        start = time.perf_counter()
        for step in range(first, last + 1, STEP_US):
            channel.publish_state(state(1, step))
        channel.wait_for_step(last, WAIT_S * 10)
        figures["channel_throughput_per_s"] = args.flood / (time.perf_counter() - start)

        tell("quit")
        echo.wait(WAIT_S)
        channel.close()
        for entity in (pong, ping, flood, token, child_seen):
            entity.undeclare()

    for name, samples in (("raw", raw_us), ("raw_codec", codec_us), ("channel", channel_us)):
        figures[f"{name}_rtt_p50_us"] = statistics.median(samples)
        figures[f"{name}_rtt_p99_us"] = percentile(samples, 0.99)
    figures["rtt_p50_ratio"] = figures["channel_rtt_p50_us"] / figures["raw_rtt_p50_us"]
    figures["rtt_p99_ratio"] = figures["channel_rtt_p99_us"] / figures["raw_rtt_p99_us"]
    figures["rtt_p50_ratio_to_raw_codec"] = figures["channel_rtt_p50_us"] / figures["raw_codec_rtt_p50_us"]

    print(f"state payload {len(state_bytes)} B, epoch payload {len(epoch_bytes)} B")
    for name, value in figures.items():
        print(f"{name:28s} {value:14,.2f}")
    target = "met" if figures["rtt_p50_ratio"] <= 1.25 else "NOT met"
    print(f"target p50 within 1.25x of raw zenoh: {target}")
    if args.json:
        print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
