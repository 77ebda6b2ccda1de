"""An agent waiting for its vehicle's first heartbeat ends as soon as it is asked to stop.

A supervisor that gives up on one vehicle's preflight stops every agent. One whose vehicle had
sent nothing yet (the simulator waits for every client before it starts) used to wait out its
whole preflight timeout first: a group mate's refused connection held the run for a minute.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest

from gcs.agents.agent import Agent, AgentOutcome, AgentSettings
from gcs.agents.neighbours import ChannelConfig
from protocols.mission import load_mission
from tests.integration.channel.conftest import loopback_endpoint
from tests.scenarios.conftest import MISSIONS

pytestmark = pytest.mark.integration


@pytest.fixture
def silent_vehicle() -> Iterator[str]:
    """A TCP port that takes the connection and never says a word."""
    with socket.create_server(("127.0.0.1", 0)) as server:
        yield f"tcp:127.0.0.1:{server.getsockname()[1]}"


def test_a_stop_ends_the_wait_for_the_first_heartbeat(silent_vehicle: str) -> None:
    mission = load_mission(MISSIONS / "paper-s1-diamond.yaml")
    settings = AgentSettings(
        silent_vehicle, ChannelConfig(listen=[loopback_endpoint()]), preflight_timeout_s=600.0
    )
    stop = threading.Event()
    agent = Agent(mission, 1, settings, stop=stop)
    ended: list[AgentOutcome] = []
    thread = threading.Thread(target=lambda: ended.append(agent.run()), daemon=True)
    thread.start()
    time.sleep(0.5)  # connected, and waiting
    stop.set()
    thread.join(60.0)  # a hang guard, far inside the 600 s it would otherwise wait
    assert not thread.is_alive(), "the agent waited on for its heartbeat after the stop"
    (outcome,) = ended
    assert outcome.status == "failed"
    assert "stopped before its first heartbeat" in outcome.reason
