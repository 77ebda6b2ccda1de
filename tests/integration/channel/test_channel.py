"""NeighbourChannel over real zenoh sessions: other processes (peer_driver.py) and this one.

Every test uses its own swarm id and loopback endpoints on free ports, with multicast scouting
off, so these tests never meet another engineer's sessions.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator

import pytest
import zenoh

from gcs.agents.neighbours import ChannelConfig, NeighbourChannel, PresenceKind, StepTimeoutError
from protocols import keys
from protocols.codec import FormationEpoch, encode_epoch, encode_state
from tests.integration.channel.conftest import loopback_endpoint
from tests.integration.channel.peer_driver import state_for

pytestmark = pytest.mark.integration

PRESENCE_TIMEOUT_S = 1.0
WAIT_S = 20.0  # generous bound on waits for things that must happen: the machine is shared
STEP_US = 20_000


@pytest.fixture
def hub() -> Iterator[tuple[NeighbourChannel, str]]:
    """Vehicle 1's channel in this process, listening on a free loopback port that others connect to."""
    endpoint = loopback_endpoint()
    swarm = f"t{endpoint.rsplit(':', 1)[1]}"
    channel = NeighbourChannel(
        swarm, 1, [2], ChannelConfig(listen=[endpoint], presence_timeout_s=PRESENCE_TIMEOUT_S)
    )
    yield channel, endpoint
    channel.close()


def test_states_flow_both_ways(hub: tuple[NeighbourChannel, str], spawn_peer) -> None:
    channel, endpoint = hub
    peer = spawn_peer(channel.swarm, 2, [1], connect=[endpoint])
    assert channel.wait_for_presence([2], WAIT_S) == frozenset()
    assert peer.call(op="wait_presence", ids=[1], timeout_s=WAIT_S) == {"absent": []}

    channel.publish_state(state_for(1, STEP_US, channel.next_seq()))
    assert peer.call(op="wait_step", t_us=STEP_US, timeout_s=WAIT_S) == {
        "ok": [1],
        "pos": {"1": [1.0, 0.02, 10.0]},
    }
    peer.call(op="publish", t_us=STEP_US)
    states = channel.wait_for_step(STEP_US, WAIT_S)
    assert states == {2: state_for(2, STEP_US, 0)}
    latest = channel.latest(2)
    assert latest is not None and latest[0] == state_for(2, STEP_US, 0)
    assert channel.stats.received == 1 and channel.stats.published == 1 and channel.stats.malformed == 0


def test_step_wait_blocks_for_a_late_publisher_then_releases(
    hub: tuple[NeighbourChannel, str], spawn_peer
) -> None:
    channel, endpoint = hub
    channel.set_neighbours([2, 3])
    prompt = spawn_peer(channel.swarm, 2, [], connect=[endpoint])
    late = spawn_peer(channel.swarm, 3, [], connect=[endpoint])
    assert channel.wait_for_presence([2, 3], WAIT_S) == frozenset()
    prompt.call(op="publish", t_us=STEP_US)

    with pytest.raises(StepTimeoutError) as timeout:
        channel.wait_for_step(STEP_US, 0.3)
    assert timeout.value.missing == {3} and not timeout.value.gone
    assert set(timeout.value.received) == {2}

    result: dict = {}
    waiter = threading.Thread(target=lambda: result.update(channel.wait_for_step(STEP_US, WAIT_S)))
    waiter.start()
    assert not result  # vehicle 3 has not published: the wait cannot have returned
    late.call(op="publish", t_us=STEP_US)
    waiter.join(WAIT_S + 5)
    assert not waiter.is_alive()
    assert result == {2: state_for(2, STEP_US, 0), 3: state_for(3, STEP_US, 0)}


def test_a_killed_process_is_reported_gone_within_the_presence_timeout(
    hub: tuple[NeighbourChannel, str], spawn_peer
) -> None:
    channel, endpoint = hub
    peer = spawn_peer(channel.swarm, 2, [], connect=[endpoint], presence_timeout_s=PRESENCE_TIMEOUT_S)
    assert channel.wait_for_presence([2], WAIT_S) == frozenset()
    assert [(e.sysid, e.kind) for e in channel.presence_events()] == [(2, PresenceKind.JOINED)]

    killed_s = time.monotonic()
    peer.kill()
    assert channel.wait_until_gone([2], PRESENCE_TIMEOUT_S) == frozenset()
    assert time.monotonic() - killed_s <= PRESENCE_TIMEOUT_S
    events = channel.presence_events()
    assert [(e.sysid, e.kind) for e in events] == [(2, PresenceKind.LEFT)]
    # A step wait on a neighbour that has left ends at once, naming it.
    with pytest.raises(StepTimeoutError) as timeout:
        channel.wait_for_step(STEP_US, WAIT_S)
    assert timeout.value.gone == {2}


def test_a_frozen_process_is_reported_gone_when_the_lease_expires(
    hub: tuple[NeighbourChannel, str], spawn_peer
) -> None:
    """SIGSTOP keeps the TCP link open, as a lost host or cable would: only the lease notices."""
    channel, endpoint = hub
    peer = spawn_peer(channel.swarm, 2, [], connect=[endpoint], presence_timeout_s=PRESENCE_TIMEOUT_S)
    assert channel.wait_for_presence([2], WAIT_S) == frozenset()
    peer.process.send_signal(signal.SIGSTOP)
    try:
        # The lease is PRESENCE_TIMEOUT_S; allow for zenoh's lease check period and a busy machine.
        assert channel.wait_until_gone([2], 2 * PRESENCE_TIMEOUT_S + 1.0) == frozenset()
    finally:
        peer.process.send_signal(signal.SIGCONT)
    # Once it runs again it reconnects and is reported back.
    assert channel.wait_for_presence([2], WAIT_S) == frozenset()


def test_gossip_connects_peers_directly_and_the_mesh_survives_the_first_listener(spawn_peer) -> None:
    endpoint = loopback_endpoint()
    swarm = f"g{endpoint.rsplit(':', 1)[1]}"
    first = spawn_peer(swarm, 1, [], listen=[endpoint])
    second = spawn_peer(swarm, 2, [3], connect=[endpoint])
    third = spawn_peer(swarm, 3, [2], connect=[endpoint])
    assert second.call(op="wait_presence", ids=[1, 3], timeout_s=WAIT_S) == {"absent": []}
    assert third.call(op="wait_presence", ids=[1, 2], timeout_s=WAIT_S) == {"absent": []}
    # 2 and 3 only know 1's endpoint, yet they are directly connected to each other.
    assert third.ready["zid"] in second.call(op="peers")["peers"]

    first.kill()
    second.call(op="publish", t_us=STEP_US)
    assert third.call(op="wait_step", t_us=STEP_US, timeout_s=WAIT_S)["ok"] == [2]
    third.call(op="publish", t_us=STEP_US)
    assert second.call(op="wait_step", t_us=STEP_US, timeout_s=WAIT_S)["ok"] == [3]


def test_malformed_payloads_are_counted_and_dropped(hub: tuple[NeighbourChannel, str]) -> None:
    channel, endpoint = hub
    swarm = channel.swarm
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("connect/endpoints", f'["{endpoint}"]')
    with zenoh.open(config) as raw:
        token = raw.liveliness().declare_token(keys.liveliness_key(swarm, 2))
        assert channel.wait_for_presence([2], WAIT_S) == frozenset()
        # The raw session must know the channel's subscription before it puts (declarations are
        # asynchronous): the channel declares its token after its subscribers.
        seen = threading.Event()
        sub = raw.liveliness().declare_subscriber(
            keys.liveliness_key(swarm, 1), lambda _sample: seen.set(), history=True
        )
        assert seen.wait(WAIT_S)
        key = keys.state_key(swarm, 2)
        raw.put(key, b"\x01\x01 not a state")
        raw.put(key, encode_state(state_for(3, STEP_US, 0)))  # valid, but not vehicle 2's
        raw.put(keys.formation_key(swarm), b"\x01\x02\x00")
        raw.put(keys.formation_key(swarm), encode_epoch(FormationEpoch(1, "diamond", 0, {}, {}, {})))
        raw.put(key, encode_state(state_for(2, STEP_US, 0)))
        # Each valid payload follows the malformed ones on its key, so once it is in, they were seen.
        assert channel.wait_for_step(STEP_US, WAIT_S) == {2: state_for(2, STEP_US, 0)}
        assert channel.wait_for_epoch(1, WAIT_S) is not None
        stats = channel.stats
        assert (stats.malformed, stats.received, stats.epochs_received) == (3, 1, 1)
        assert stats.last_error.startswith(f"swarm/{swarm}/")
        sub.undeclare()
        token.undeclare()


def test_formation_epochs_reach_every_agent_and_neighbours_change(hub: tuple[NeighbourChannel, str]) -> None:
    channel, endpoint = hub
    clock = [100.0]
    other = NeighbourChannel(
        channel.swarm, 2, [1], ChannelConfig(connect=[endpoint]), clock_s=lambda: clock[0]
    )
    try:
        assert other.wait_for_presence([1], WAIT_S) == frozenset()
        assert channel.wait_for_presence([2], WAIT_S) == frozenset()
        first = FormationEpoch(
            1, "diamond", 0, {1: 0, 2: 0}, {0: 1}, {1: (0, 0, 0), 2: (-2, -2, 0)}, ((2, 1),)
        )
        second = FormationEpoch(
            2, "line", 5_000_000, {1: 0, 2: 0}, {0: 1}, {1: (0, 0, 0), 2: (0, -2, 0)}, ((2, 1),), cause="gap"
        )
        channel.publish_epoch(first)
        channel.publish_epoch(second)
        assert other.wait_for_epoch(2, WAIT_S) == second
        assert other.epoch_at(4_999_999) == first and other.epoch_at(5_000_000) == second
        assert other.epoch(1) == first and other.epoch(2) == second and other.epoch(3) is None
        assert channel.wait_for_epoch(2, WAIT_S) == second  # the publisher hears its own epochs
        assert other.wait_for_epoch(3, 0.05) is None

        # States are kept whatever the neighbour set, so a vehicle that becomes a neighbour at an
        # epoch is known at the step the epoch takes effect.
        other.set_neighbours([])
        channel.publish_state(state_for(1, STEP_US, 0))
        assert other.wait_for_step(STEP_US, 0.0) == {}
        other.set_neighbours([1])
        assert other.wait_for_step(STEP_US, WAIT_S) == {1: state_for(1, STEP_US, 0)}
        other.set_neighbours([])
        other.set_neighbours([1])
        assert other.wait_for_step(STEP_US, 0.0) == {1: state_for(1, STEP_US, 0)}

        received_latest = other.latest(1)
        assert received_latest is not None and received_latest[1] == 0.0
        clock[0] += 0.25
        received_latest = other.latest(1)
        assert received_latest is not None and received_latest[1] == pytest.approx(0.25)
    finally:
        other.close()
        other.close()  # idempotent
    assert channel.wait_until_gone([2], WAIT_S) == frozenset()


def test_several_threads_may_wait_at_once(hub: tuple[NeighbourChannel, str]) -> None:
    channel, endpoint = hub
    other = NeighbourChannel(channel.swarm, 2, [1], ChannelConfig(connect=[endpoint]))
    try:
        assert other.wait_for_presence([1], WAIT_S) == frozenset()
        assert channel.wait_for_presence([2], WAIT_S) == frozenset()
        results: list[object] = []
        waiters = [
            threading.Thread(target=lambda: results.append(channel.wait_for_step(STEP_US, WAIT_S))),
            threading.Thread(target=lambda: results.append(channel.wait_for_step(STEP_US, WAIT_S))),
            threading.Thread(target=lambda: results.append(channel.wait_for_epoch(1, WAIT_S))),
        ]
        for waiter in waiters:
            waiter.start()
        other.publish_state(state_for(2, STEP_US, 0))
        epoch = FormationEpoch(1, "diamond", 0, {1: 0, 2: 0}, {0: 1}, {1: (0, 0, 0), 2: (-2, -2, 0)})
        other.publish_epoch(epoch)
        for waiter in waiters:
            waiter.join(WAIT_S + 5)
            assert not waiter.is_alive()
        expected = {2: state_for(2, STEP_US, 0)}
        assert sorted(map(repr, results)) == sorted(map(repr, [expected, expected, epoch]))
    finally:
        other.close()
