"""Delay and jitter on the lab's host links without netem: each host's port is a pair of TAP devices
joined by this process, which holds the frames a host sends until their release time.

Why in user space: the kernel this lab was built on has no ``sch_netem`` (nor ``fq`` or ``etf``,
which would honour a BPF program's departure times, nor an nftables ``queue``); ``htb`` and
``tbf`` only shape rates. A TAP device hands whole Ethernet frames to a process, so this is a link
emulator below IP, as netem is: every frame of every protocol (ARP, TCP segments, their ACKs,
retransmissions) is delayed alike, and zenoh's peers still connect to each other end to end (their
TCP/TLS connections run between the hosts' own addresses, nothing is terminated or relayed here).

One :class:`DelayLine` per host link and direction: a frame read at ``a`` is released at
``max(a + delay + u, previous release)``, ``u`` drawn uniformly in ``[-jitter, +jitter]`` from a
seeded generator. The ``max`` keeps the frames of a direction in order, as one path through a
queue does (netem with jitter reorders; TCP over it would see reordering a real path rarely
shows), so with jitter a frame can wait past its own draw behind an earlier one; never less. The
host's sending is delayed, the frames towards it are forwarded at once (netem on the host's
egress did the same): one way between two hosts is one ``delay``, a round trip two.

What it costs, and is not netem: a frame read late (the process was not scheduled) is late by that
much, and a release is as punctual as the process's wake-up, so on a loaded machine the delays are
the configured ones *plus* scheduling latency; never shorter. To keep that small the process asks
for the real-time scheduling class (``SCHED_FIFO``, the lowest priority; it sleeps in ``poll``
between frames, so it takes the CPU only for the moments it forwards), and runs without if refused.
Frames are never dropped here (loss is the lab's nftables table), unless a direction holds
:data:`QUEUE_LIMIT` frames.

Run by :class:`~tests.integration.netns.lab.Lab` as a process of its own (standard library only,
started with the file's path), so that the test's own threads never stall a link::

    delay_link.py HOST_NS:HOST_DEV:SWITCH_NS:SWITCH_DEV ... [--seed N]

It attaches to the persistent TAP devices named (``ip tuntap add … mode tap``), entering each
namespace in turn; prints ``ready``; then reads commands on stdin, one JSON object a line:
``{"delay_ms": 50, "jitter_ms": 10}`` (answered ``ok``) for every link. End of stdin ends it.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import ctypes
import fcntl
import json
import os
import random
import select
import struct
import sys
import time
from dataclasses import dataclass

QUEUE_LIMIT = 10_000  # frames held per direction (netem's default limit is 1000)
_FRAME_MAX = 65_536
_TUNSETIFF = 0x400454CA
_IFF_TAP = 0x0002
_IFF_NO_PI = 0x1000
_CLONE_NEWNET = 0x40000000


@dataclass(frozen=True)
class LinkDelay:
    """What a host's sending meets on its link: a delay and a jitter (ms, uniform ±jitter)."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.jitter_ms <= self.delay_ms):
            raise ValueError(f"jitter {self.jitter_ms} ms must be within 0..delay ({self.delay_ms} ms)")


class DelayLine:
    """Frames of one direction of a link, each held until its release time (seconds, one clock).

    Pure (no I/O, no clock): the caller says when a frame arrived and asks what is due.
    """

    def __init__(self, delay: LinkDelay, rng: random.Random) -> None:
        self.delay = delay
        self._rng = rng
        self._queue: collections.deque[tuple[float, bytes]] = collections.deque()
        self._last_release_s = float("-inf")
        self.dropped = 0

    def push(self, frame: bytes, arrival_s: float) -> float | None:
        """Hold ``frame``, read at ``arrival_s``; its release time, or None if the queue was full."""
        if len(self._queue) >= QUEUE_LIMIT:
            self.dropped += 1
            return None
        jitter_s = self.delay.jitter_ms * 1e-3
        draw_s = self._rng.uniform(-jitter_s, jitter_s) if jitter_s > 0.0 else 0.0
        release_s = max(arrival_s + self.delay.delay_ms * 1e-3 + draw_s, self._last_release_s)
        self._last_release_s = release_s
        self._queue.append((release_s, frame))
        return release_s

    def next_release_s(self) -> float | None:
        """When the oldest held frame is due (None: nothing held)."""
        return self._queue[0][0] if self._queue else None

    def due(self, now_s: float) -> list[bytes]:
        """The held frames whose release time is ``now_s`` or earlier, in the order they came."""
        frames = []
        while self._queue and self._queue[0][0] <= now_s:
            frames.append(self._queue.popleft()[1])
        return frames


def _enter(namespace: str) -> None:
    """Move this (single-threaded) process into the named network namespace."""
    libc = ctypes.CDLL(None, use_errno=True)
    fd = os.open(f"/run/netns/{namespace}", os.O_RDONLY)
    try:
        if libc.setns(fd, _CLONE_NEWNET) != 0:
            raise OSError(ctypes.get_errno(), f"setns into {namespace}")
    finally:
        os.close(fd)


def _attach(namespace: str, device: str) -> int:
    """A non-blocking descriptor of the persistent TAP ``device`` in ``namespace``."""
    _enter(namespace)
    fd = os.open("/dev/net/tun", os.O_RDWR | os.O_NONBLOCK)
    fcntl.ioctl(fd, _TUNSETIFF, struct.pack("16sH22x", device.encode(), _IFF_TAP | _IFF_NO_PI))
    return fd


def _drain(fd: int) -> list[bytes]:
    frames = []
    while True:
        try:
            frames.append(os.read(fd, _FRAME_MAX))
        except BlockingIOError:
            return frames


def _send(fd: int, frame: bytes) -> None:
    with contextlib.suppress(OSError):  # the device went down (the lab is closing): lost, as on a wire
        os.write(fd, frame)


def serve(pairs: list[tuple[int, int]], seed: int) -> None:
    """Forward between each (host, switch) descriptor pair until stdin ends: host frames through
    a :class:`DelayLine`, switch frames at once."""
    lines = {host: DelayLine(LinkDelay(), random.Random(seed * 100 + n)) for n, (host, _) in enumerate(pairs)}
    peer = {fd: other for host, switch in pairs for fd, other in ((host, switch), (switch, host))}
    stdin = sys.stdin.fileno()
    poller = select.poll()
    for fd in [stdin, *peer]:
        poller.register(fd, select.POLLIN)
    print("ready", flush=True)
    while True:
        releases = [r for r in (line.next_release_s() for line in lines.values()) if r is not None]
        timeout_ms = None
        if releases:
            timeout_ms = max(0.0, (min(releases) - time.monotonic()) * 1e3)
            timeout_ms = int(timeout_ms) + (timeout_ms % 1 > 0)  # never wake before the release
        for fd, _events in poller.poll(timeout_ms):
            if fd == stdin:
                command = sys.stdin.readline()
                if not command:
                    return
                shape = json.loads(command)
                for line in lines.values():
                    line.delay = LinkDelay(float(shape["delay_ms"]), float(shape["jitter_ms"]))
                print("ok", flush=True)
                continue
            now_s = time.monotonic()
            for frame in _drain(fd):
                if fd in lines:
                    lines[fd].push(frame, now_s)
                else:
                    _send(peer[fd], frame)
        now_s = time.monotonic()
        for host, line in lines.items():
            for frame in line.due(now_s):
                _send(peer[host], frame)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("links", nargs="+", help="HOST_NS:HOST_DEV:SWITCH_NS:SWITCH_DEV")
    parser.add_argument("--seed", type=int, default=0, help="seed of the jitter draws")
    args = parser.parse_args()
    with contextlib.suppress(OSError):  # see the module docstring
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    pairs = []
    for link in args.links:
        host_ns, host_dev, switch_ns, switch_dev = link.split(":")
        pairs.append((_attach(host_ns, host_dev), _attach(switch_ns, switch_dev)))
    serve(pairs, args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
