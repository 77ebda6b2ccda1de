"""The external agents' messages: an agent's report and the supervisor's land request round-trip,
malformed payloads are refused with a reason, and their keys are the swarm's and parse back."""

from __future__ import annotations

import pytest

from protocols import keys
from protocols.codec import (
    AgentReport,
    CodecError,
    FormationEpoch,
    decode_land_request,
    decode_report,
    encode_epoch,
    encode_land_request,
    encode_report,
)

OUTCOME = AgentReport(
    3, "lost", "vehicle 3 was lost", (1, 2), True, 12_340_000, False, "", "/runs/a/vehicle-3.tlog"
)
ERROR = AgentReport(4, error="vehicle 4 (F3): no heartbeat within 30 s")


@pytest.mark.parametrize("report", [OUTCOME, ERROR, AgentReport(5, "landed", detected=True)])
def test_a_report_round_trips(report: AgentReport) -> None:
    assert decode_report(encode_report(report)) == report


def test_a_land_request_round_trips() -> None:
    assert decode_land_request(encode_land_request("time limit")) == "time limit"


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        (encode_report(OUTCOME)[:-3], "report payload of .* bytes ends inside the tlog path"),
        (encode_report(OUTCOME) + b"x", "report payload is .* more than its sections hold"),
        (encode_report(OUTCOME)[:3] + bytes([0x80]) + encode_report(OUTCOME)[4:], "unknown bits"),
        (encode_land_request("stop"), "message type LAND where REPORT was expected"),
        (encode_epoch(FormationEpoch(0, "f", 0, {1: 0}, {0: 1}, {1: (0.0, 0.0, 0.0)})), "EPOCH where REPORT"),
    ],
)
def test_a_malformed_report_is_refused(payload: bytes, message: str) -> None:
    with pytest.raises(CodecError, match=message):
        decode_report(payload)


def test_a_report_without_outcome_or_error_cannot_be_made() -> None:
    with pytest.raises(CodecError, match="neither"):
        AgentReport(1)


def test_the_keys_are_the_swarms_and_parse_back() -> None:
    assert keys.report_key("alpha", 7) == "swarm/alpha/v/7/report"
    assert keys.land_key("alpha") == "swarm/alpha/land"
    assert keys.sysid_from_report_key("alpha", keys.report_key("alpha", 7)) == 7
    assert keys.sysid_from_report_key("alpha", keys.state_key("alpha", 7)) is None
    assert keys.sysid_from_report_key("beta", keys.report_key("alpha", 7)) is None
    for key in (keys.report_key("alpha", 7), keys.land_key("alpha")):
        assert key.startswith(keys.swarm_selector("alpha").removesuffix("**"))  # the members' ACL covers it
