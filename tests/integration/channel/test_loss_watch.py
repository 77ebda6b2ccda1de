"""The loss watch (gcs.agents.loss_watch) over real zenoh sessions: a neighbour is lost when its agent
says it left the formation, when its process dies (zenoh withdraws its token), or when it has been
silent for ``vehicle_loss_s`` of the swarm clock; one that missed a step is only a suspect."""

from __future__ import annotations

import dataclasses
import signal
from collections.abc import Iterator

import pytest

from gcs.agents.loss_watch import LossWatch
from gcs.agents.neighbours import ChannelConfig, NeighbourChannel
from protocols.codec import StateFlags
from tests.integration.channel.conftest import loopback_endpoint
from tests.integration.channel.peer_driver import state_for

pytestmark = pytest.mark.integration

WAIT_S = 20.0
PRESENCE_TIMEOUT_S = 1.0
STEP_US = 20_000
LOSS_US = 400_000
START_US = 100_000
FLYING = StateFlags.ARMED | StateFlags.OFFBOARD


@pytest.fixture
def hub() -> Iterator[tuple[NeighbourChannel, str]]:
    endpoint = loopback_endpoint()
    swarm = f"lw{endpoint.rsplit(':', 1)[1]}"
    config = ChannelConfig(listen=[endpoint], presence_timeout_s=PRESENCE_TIMEOUT_S)
    with NeighbourChannel(swarm, 1, [2, 3, 4], config) as channel:
        yield channel, endpoint


def test_left_dead_and_silent_neighbours_are_lost_and_a_late_one_is_a_suspect(
    hub: tuple[NeighbourChannel, str], spawn_peer
) -> None:
    channel, endpoint = hub
    config = ChannelConfig(connect=[endpoint], presence_timeout_s=PRESENCE_TIMEOUT_S)
    dead = spawn_peer(channel.swarm, 3, [1], connect=[endpoint], presence_timeout_s=PRESENCE_TIMEOUT_S)
    with (
        NeighbourChannel(channel.swarm, 2, [1], config) as flying,
        NeighbourChannel(channel.swarm, 4, [1], config) as leaving,
    ):
        assert channel.wait_for_presence([2, 3, 4], WAIT_S) == frozenset()
        watch = LossWatch(channel, LOSS_US, STEP_US, START_US)
        watch.watch(frozenset({2, 3, 4}), START_US)
        dead.call(op="publish", t_us=START_US - 4 * STEP_US)  # a ground state, then nothing
        for t_us in (START_US + STEP_US, START_US + 2 * STEP_US):
            flying.publish_state(dataclasses.replace(state_for(2, t_us, flying.next_seq()), flags=FLYING))
        leaving.publish_state(
            dataclasses.replace(state_for(4, START_US + 2 * STEP_US, 0), flags=StateFlags.ARMED)
        )
        channel.set_neighbours([3])
        assert channel.wait_for_step_reached(START_US - 4 * STEP_US, WAIT_S).keys() == {3}
        channel.set_neighbours([2, 4])
        assert channel.wait_for_step(START_US + 2 * STEP_US, WAIT_S).keys() == {2, 4}

        found = watch.judge(START_US + 3 * STEP_US)
        assert list(found) == [4] and found[4].startswith("left the formation")
        assert watch.suspects == {3}  # missed steps, but silent for less than LOSS_US

        dead.process.send_signal(signal.SIGKILL)
        assert channel.wait_until_gone([3], WAIT_S) == frozenset()
        found = watch.judge(START_US + 4 * STEP_US)
        assert list(found) == [3] and "left the neighbour channel" in found[3]

        # Swarm time, not wall time: vehicle 2 is silent only once the steps have run LOSS_US past it.
        assert watch.judge(START_US + 2 * STEP_US + LOSS_US - STEP_US) == {}
        found = watch.judge(START_US + 2 * STEP_US + LOSS_US)
        assert list(found) == [2] and "no state since t=0.14 s" in found[2]
        assert watch.absent == {2, 3, 4}
