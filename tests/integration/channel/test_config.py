"""ChannelConfig validation and session-opening errors: one-line UserErrors, never tracebacks."""

from __future__ import annotations

import pytest

from gcs.agents.neighbours import ChannelConfig, NeighbourChannel
from protocols.errors import UserError
from tests.integration.channel.conftest import loopback_endpoint


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"mode": "router"}, "mode 'router'"),
        ({"listen": ["127.0.0.1:7447"]}, "listen endpoint '127.0.0.1:7447'"),
        ({"connect": ["tcp/127.0.0.1:1", 7]}, "connect endpoint 7"),
        ({"mode": "client"}, "names no router"),
        ({"presence_timeout_s": 0.0}, "presence_timeout_s"),
        ({"step_history": 0}, "step_history"),
    ],
)
def test_bad_configuration_is_a_user_error_naming_the_field(options: dict, match: str) -> None:
    with pytest.raises(UserError, match=match):
        ChannelConfig(**options)


def test_endpoint_lists_are_frozen_to_tuples() -> None:
    config = ChannelConfig(listen=["tcp/127.0.0.1:7447"], connect=["tcp/127.0.0.1:7448"])
    assert config.listen == ("tcp/127.0.0.1:7447",) and config.connect == ("tcp/127.0.0.1:7448",)


@pytest.mark.parametrize(("own", "neighbours", "match"), [(0, [], "system id 0"), (2, [2], "own neighbour")])
def test_bad_ids_are_user_errors_before_any_session_opens(
    own: int, neighbours: list[int], match: str
) -> None:
    with pytest.raises(UserError, match=match):
        NeighbourChannel("alpha", own, neighbours)


@pytest.mark.integration
def test_a_client_without_its_router_fails_with_a_user_error_naming_the_endpoint() -> None:
    endpoint = loopback_endpoint()  # nothing listens there
    with pytest.raises(UserError, match=f"vehicle 3 could not open a zenoh session.*{endpoint}"):
        NeighbourChannel("alpha", 3, [], ChannelConfig(mode="client", connect=[endpoint]))
