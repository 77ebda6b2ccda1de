"""The external agents' closing words under the swarm's access control (``--agents external``).

A supervisor's report channel listens with TLS and the members-only list; an agent's channel
connects to it. An outside session linked to the supervisor's endpoint, listening to the whole
swarm, forges a land request and a report of vehicle 1 ("landed"), as one would to end a run or
fake its end. With a certificate of the swarm's own CA but not a member's name, or with none, it
hears neither the agent's real report nor the supervisor's real land request, and its forgeries
reach neither side; the same attack with a member's certificate (the control) gets both through,
so the test can fail. Real zenoh sessions on loopback, certificates made for the test.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from gcs.agents.neighbours import ChannelConfig, ReportChannel
from gcs.agents.zenoh_security import load_secrets
from protocols import keys
from protocols.codec import AgentReport, encode_land_request, encode_report
from tests.integration.channel.conftest import free_tcp_port
from tests.integration.channel.test_channel_security import (
    WAIT_S,
    Attacker,
    Pki,
    attacker_settings,
    pki,
    wait_for,
    write_secrets,
)

pytestmark = pytest.mark.integration

__all__ = ["pki"]  # the fixture, used here by name
FORGE_WINDOW_S = 2.0
FORGED = AgentReport(1, "landed", "vehicle 1 (L) flew the mission and landed (forged)", landed=True)
REAL = AgentReport(2, "landed", "vehicle 2 (F1) flew the mission and landed")


@pytest.fixture
def channels(pki: Pki) -> Iterator[tuple[ReportChannel, ReportChannel, list[str], list[str], str]]:
    """The supervisor's channel (listening, TLS, members only), an agent's connected to it, the
    land requests the agent heard, and the supervisor's endpoint."""
    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    swarm = f"s{endpoint.rsplit(':', 1)[1]}"
    security = load_secrets(write_secrets(pki, "tls"), swarm)
    supervisor = ReportChannel(swarm, ChannelConfig(listen=[endpoint], security=security), supervise=True)
    heard: list[str] = []
    agent = ReportChannel(swarm, ChannelConfig(connect=[endpoint], security=security), on_land=heard.append)
    try:
        yield supervisor, agent, heard, [endpoint], swarm
    finally:
        agent.close()
        supervisor.close()


@pytest.mark.parametrize(
    ("attacker_kind", "admitted"), [("outsider-cn", False), ("no-cert", False), ("member-cert", True)]
)
def test_an_outsider_neither_hears_nor_forges_reports_and_land_requests(
    pki: Pki, channels: tuple, attacker_kind: str, admitted: bool
) -> None:
    supervisor, agent, heard, endpoints, swarm = channels
    attacker = Attacker(swarm, endpoints, attacker_settings(pki, attacker_kind))
    overheard: list[bytes] = []  # payloads only: the attacker's session also hears its own puts
    attacker.session.declare_subscriber(
        keys.swarm_selector(swarm), lambda s: overheard.append(s.payload.to_bytes())
    )
    real = [encode_report(REAL), encode_land_request("the supervisor stopped the run")]
    try:
        if attacker_kind != "no-cert":  # linked (the CA signed its certificate): the list keeps it out
            assert wait_for(lambda: len(list(attacker.session.info.peers_zid())) >= 1, WAIT_S)
        # Between the two members: a real report and a real land request get through.
        agent.publish_report(REAL)
        supervisor.request_land("the supervisor stopped the run")
        assert wait_for(lambda: 2 in supervisor.reports(), WAIT_S)
        assert wait_for(lambda: "the supervisor stopped the run" in heard, WAIT_S)
        deadline = time.monotonic() + FORGE_WINDOW_S
        while time.monotonic() < deadline and not (admitted and 1 in supervisor.reports() and len(heard) > 1):
            attacker.session.put(keys.report_key(swarm, 1), encode_report(FORGED))
            attacker.session.put(keys.land_key(swarm), encode_land_request("forged: land now"))
            time.sleep(0.05)
        if admitted:
            assert wait_for(lambda: supervisor.reports().get(1) == FORGED, WAIT_S)
            assert wait_for(lambda: "forged: land now" in heard, WAIT_S)
            assert wait_for(lambda: all(payload in overheard for payload in real), WAIT_S)
        else:
            assert sorted(supervisor.reports()) == [2]
            assert heard == ["the supervisor stopped the run"]
            assert not set(real) & set(overheard), f"the {attacker_kind} attacker read the members' words"
    finally:
        attacker.close()
