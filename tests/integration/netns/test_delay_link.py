"""The lab's delay link on its real path: datagrams from one host's namespace to another's cross
two TAP devices, the bridge and the delay link process (``delay_link.py``). One-way times from the
shared monotonic clock (``udp_probe.py``). Asserted: what the link promises (every datagram, in
order, none sooner than the delay less the jitter), never how fast the machine is."""

from __future__ import annotations

import pytest

from tests.integration.netns.lab import Lab, Shape

pytestmark = pytest.mark.integration

_COUNT = 100


@pytest.mark.parametrize(("delay_ms", "jitter_ms"), [(0.0, 0.0), (40.0, 10.0)])
def test_the_link_delivers_every_datagram_in_order_and_never_early(
    delayed_lab: Lab, delay_ms: float, jitter_ms: float
) -> None:
    delayed_lab.shape(Shape(delay_ms=delay_ms, jitter_ms=jitter_ms))
    arrivals = delayed_lab.one_way_s(1, 2, _COUNT, 0.005)  # host 1 to host 2, one every 5 ms
    assert [seq for seq, _ in arrivals] == list(range(_COUNT))
    assert min(one_way for _, one_way in arrivals) >= (delay_ms - jitter_ms) * 1e-3
