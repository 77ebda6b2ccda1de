"""The lab's delay link on its real path: datagrams from one host's namespace to another's cross
two TAP devices, the bridge and the delay link process (``delay_link.py``). One-way times from the
shared monotonic clock (``udp_probe.py``). Asserted: what the link promises (every datagram, in
order, none sooner than the delay less the jitter), never how fast the machine is."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.integration.netns.lab import Lab, Shape

pytestmark = pytest.mark.integration

_PROBE = str(Path(__file__).with_name("udp_probe.py"))
_PORT = "47999"
_COUNT = 100


def _one_way_s(lab: Lab) -> list[tuple[int, float]]:
    """Send :data:`_COUNT` probes from host 1 to host 2, one every 5 ms; what host 2 received."""

    def on(host: int, *command: str) -> list[str]:
        return ["ip", "netns", "exec", lab.namespace(host), sys.executable, _PROBE, *command]

    receiver = subprocess.Popen(on(2, "receive", _PORT, str(_COUNT), "3"), stdout=subprocess.PIPE, text=True)
    assert receiver.stdout is not None
    try:
        assert receiver.stdout.readline().strip() == "listening"
        subprocess.run(on(1, "send", lab.address(2), _PORT, str(_COUNT), "0.005"), check=True, timeout=60)
        return [(seq, one_way) for seq, one_way in json.loads(receiver.stdout.readline())]
    finally:
        receiver.wait(timeout=30)
        receiver.stdout.close()


@pytest.mark.parametrize(("delay_ms", "jitter_ms"), [(0.0, 0.0), (40.0, 10.0)])
def test_the_link_delivers_every_datagram_in_order_and_never_early(
    lab: Lab, delay_ms: float, jitter_ms: float
) -> None:
    lab.shape(Shape(delay_ms=delay_ms, jitter_ms=jitter_ms))
    arrivals = _one_way_s(lab)
    assert [seq for seq, _ in arrivals] == list(range(_COUNT))
    assert min(one_way for _, one_way in arrivals) >= (delay_ms - jitter_ms) * 1e-3
