"""NeighbourChannel subscriptions: neighbours only, the observer's whole swarm, epochs, "reached" waits.

All sessions live in this process and meet on a free loopback endpoint with a swarm id of their
own, so these tests never meet another engineer's sessions.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from gcs.agents.neighbours import ChannelConfig, NeighbourChannel, StepTimeoutError
from protocols.codec import FormationEpoch
from protocols.mavlink_profile import GCS_SYSTEM_ID
from tests.integration.channel.conftest import loopback_endpoint
from tests.integration.channel.peer_driver import state_for

pytestmark = pytest.mark.integration

WAIT_S = 20.0  # generous bound on waits for things that must happen: the machine is shared
STEP_US = 20_000
Open = Callable[[int, list[int]], NeighbourChannel]


@pytest.fixture
def open_channel() -> Iterator[Open]:
    """Open channels of one private swarm (the first listens, the others connect); all closed after."""
    endpoint = loopback_endpoint()
    swarm = f"s{endpoint.rsplit(':', 1)[1]}"
    opened: list[NeighbourChannel] = []

    def open_one(sysid: int, neighbours: list[int]) -> NeighbourChannel:
        config = ChannelConfig(listen=[endpoint]) if not opened else ChannelConfig(connect=[endpoint])
        channel = NeighbourChannel(swarm, sysid, neighbours, config)
        opened.append(channel)
        return channel

    yield open_one
    for channel in opened:
        channel.close()


def _publish_until_seen(publisher: NeighbourChannel, reader: NeighbourChannel, first_step: int) -> int:
    """Publish successive steps until ``reader`` holds one (declarations propagate asynchronously)."""
    step = first_step
    while True:
        publisher.publish_state(state_for(publisher.own_sysid, step * STEP_US, publisher.next_seq()))
        try:
            reader.wait_for_step_reached(step * STEP_US, 0.05)
            return step
        except StepTimeoutError:
            step += 1
            assert step < first_step + WAIT_S / 0.05, "the state never arrived"


def test_an_agent_receives_its_neighbours_and_the_observer_everyone(open_channel: Open) -> None:
    observer = open_channel(GCS_SYSTEM_ID, [])
    agent = open_channel(1, [2])
    neighbour, stranger = open_channel(2, [1]), open_channel(3, [])
    assert observer.wait_for_presence([1, 2, 3], WAIT_S) == frozenset()
    observer.set_neighbours([3])  # neighbours only to wait on them; the observer hears everyone

    _publish_until_seen(stranger, observer, 1)
    step = _publish_until_seen(neighbour, agent, 1)
    observer.set_neighbours([2])
    observer.wait_for_step_reached(step * STEP_US, WAIT_S)

    assert agent.latest(3) is None  # the stranger's states reached the observer, not the agent
    assert agent.stats.received == 1
    assert observer.latest(3) is not None and observer.latest(2) is not None


def test_an_epoch_subscribes_the_agent_to_the_vehicles_it_links(open_channel: Open) -> None:
    observer = open_channel(GCS_SYSTEM_ID, [])
    agent = open_channel(1, [])
    coming = open_channel(3, [])
    assert observer.wait_for_presence([1, 3], WAIT_S) == frozenset()
    observer.publish_epoch(
        FormationEpoch(1, "pair", 10 * STEP_US, {1: 0, 3: 0}, {0: 3}, {1: (0, 0, 0), 3: (2, 0, 0)}, ((1, 3),))
    )
    assert agent.wait_for_epoch(1, WAIT_S) is not None  # reading the epoch subscribes to vehicle 3
    agent.set_neighbours([3])
    step = _publish_until_seen(coming, agent, 1)
    assert agent.wait_for_step(step * STEP_US, WAIT_S) == {3: state_for(3, step * STEP_US, step - 1)}


def test_reached_counts_a_later_step_and_times_out_naming_who_is_behind(open_channel: Open) -> None:
    agent = open_channel(1, [2])
    neighbour = open_channel(2, [])
    step = _publish_until_seen(neighbour, agent, 3)

    reached = agent.wait_for_step_reached((step - 2) * STEP_US, WAIT_S)  # a step it skipped
    assert reached == {2: state_for(2, step * STEP_US, step - 3)}
    with pytest.raises(StepTimeoutError) as timeout:
        agent.wait_for_step(STEP_US, 0.05)  # the exact wait still wants exactly that step
    assert timeout.value.missing == {2}
    with pytest.raises(StepTimeoutError) as timeout:
        agent.wait_for_step_reached((step + 1) * STEP_US, 0.05)
    assert timeout.value.missing == {2} and not timeout.value.gone


def test_close_is_idempotent_and_a_closed_channel_subscribes_to_nothing(open_channel: Open) -> None:
    agent = open_channel(1, [2])
    agent.close()
    agent.close()
    agent.watch([3])  # no session any more: nothing to declare, and no error


def test_channels_of_one_configuration_share_a_session_and_still_see_each_other_leave(
    open_channel: Open,
) -> None:
    observer = open_channel(GCS_SYSTEM_ID, [])
    first, second = open_channel(1, [2]), open_channel(2, [1])
    # One zenoh session per configuration, and the agents' (connect to the observer's endpoint)
    # joins the observer's own rather than linking to it over loopback TCP.
    assert first.zid == second.zid == observer.zid
    assert first.wait_for_presence([2], WAIT_S) == frozenset()
    step = _publish_until_seen(second, first, 1)
    assert first.wait_for_step(step * STEP_US, WAIT_S) == {2: state_for(2, step * STEP_US, step - 1)}

    second.close()
    assert first.wait_until_gone([2], WAIT_S) == frozenset()
    assert observer.wait_until_gone([2], WAIT_S) == frozenset()
    observer.set_neighbours([1])
    _publish_until_seen(first, observer, step + 1)  # the shared session outlives the closed channel
