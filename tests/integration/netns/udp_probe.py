"""One-way UDP probes between the lab's hosts: what their link really does to a datagram's journey.

The hosts are namespaces of one machine, so ``CLOCK_MONOTONIC`` is the same clock on both ends and
a datagram's one-way time is its arrival minus the send time it carries. Standard library only,
run inside a namespace by path (``ip netns exec NS python udp_probe.py …``)::

    udp_probe.py receive PORT COUNT TIMEOUT_S   # prints one JSON list: [[seq, one_way_s], …]
    udp_probe.py send ADDRESS PORT COUNT INTERVAL_S
"""

from __future__ import annotations

import json
import socket
import struct
import sys
import time

_PROBE = struct.Struct("!Id")  # sequence number, send time (CLOCK_MONOTONIC, s)


def receive(port: int, count: int, timeout_s: float) -> list[tuple[int, float]]:
    """The (sequence, one-way seconds) of each probe received, in arrival order, until ``count``
    have come or none came for ``timeout_s``."""
    arrivals: list[tuple[int, float]] = []
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("0.0.0.0", port))
        sock.settimeout(timeout_s)
        print("listening", flush=True)
        while len(arrivals) < count:
            try:
                data = sock.recv(64)
            except TimeoutError:
                break
            now_s = time.monotonic()
            seq, sent_s = _PROBE.unpack(data)
            arrivals.append((seq, now_s - sent_s))
    return arrivals


def send(address: str, port: int, count: int, interval_s: float) -> None:
    """Send ``count`` probes, one every ``interval_s``."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        for seq in range(count):
            sock.sendto(_PROBE.pack(seq, time.monotonic()), (address, port))
            time.sleep(interval_s)


def main() -> int:
    if sys.argv[1:2] == ["receive"]:
        port, count, timeout_s = int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
        print(json.dumps(receive(port, count, timeout_s)), flush=True)
    else:
        send(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
