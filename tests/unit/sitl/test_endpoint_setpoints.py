"""The endpoint's two decoding paths for SET_ATTITUDE_TARGET act alike (no sockets).

A chunk of whole setpoint frames is decoded to field values (no pymavlink message objects); any
other chunk goes through pymavlink's parser. The same setpoint must leave the vehicle, the
counters and the lockstep echo the same either way, accepted or refused.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocols.mavlink_dialect import mavlink
from protocols.mavlink_profile import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from sitl.endpoint import VehicleEndpoint
from tests.unit.sitl.conftest import CONTROL_PERIOD_US, make_fleet, offboard

_NOSE_DOWN = [math.cos(0.05), 0.0, -math.sin(0.05), 0.0]  # NED: pitch −0.1 rad, yaw 0
_TILTED = [0.9, 0.2, -0.3, 0.1]  # norm 0.975: beyond the tolerance, refused

# Each case: target system, type_mask, quaternion, roll rate, thrust.
_CASES = {
    "attitude and thrust": (1, 0b0000_0111, _NOSE_DOWN, 0.0, 0.62),
    "broadcast target": (0, 0b0000_0111, _NOSE_DOWN, 0.0, 0.4),
    "thrust ignored": (1, 0b0100_0111, _NOSE_DOWN, 0.0, 0.9),
    "attitude ignored": (1, 0b1000_0111, [0.0, 0.0, 0.0, 0.0], 0.0, 0.55),
    "zero body rates": (1, 0, _NOSE_DOWN, 0.0, 0.5),
    "non-unit quaternion": (1, 0b0000_0111, _TILTED, 0.0, 0.5),
    "thrust above one": (1, 0b0000_0111, _NOSE_DOWN, 0.0, 1.5),
    "rate command": (1, 0, _NOSE_DOWN, 0.3, 0.5),
    "another vehicle": (5, 0b0000_0111, _NOSE_DOWN, 0.0, 0.5),
}


def _frame(target: int, type_mask: int, q: list[float], roll_rate: float, thrust: float) -> bytes:
    sender = mavlink.MAVLink(None, GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    message = mavlink.MAVLink_set_attitude_target_message(
        4260, target, 1, type_mask, q, roll_rate, 0.0, 0.0, thrust
    )
    return bytes(message.pack(sender))


def _endpoint() -> VehicleEndpoint:
    fleet = make_fleet(count=2)
    offboard(fleet)
    fleet.step(CONTROL_PERIOD_US)
    return VehicleEndpoint(0, fleet)


@pytest.mark.parametrize("case", sorted(_CASES))
def test_a_whole_setpoint_frame_acts_as_pymavlinks_message_would(case: str) -> None:
    frame = _frame(*_CASES[case])
    whole, split = _endpoint(), _endpoint()
    whole.receive("gcs", frame)
    split.receive("gcs", frame[:5])  # a partial frame: pymavlink's parser takes the stream
    split.receive("gcs", frame[5:])
    assert not whole._parsers  # the whole frame took the values path, no parser was made

    assert whole.counters == split.counters
    assert whole.counters.messages == 1
    assert whole.last_setpoint_time_boot_ms == split.last_setpoint_time_boot_ms
    for endpoint in (whole, split):
        endpoint.fleet.step(CONTROL_PERIOD_US)
    after_whole, after_split = whole.fleet.telemetry(), split.fleet.telemetry()
    np.testing.assert_array_equal(after_whole.euler_rad, after_split.euler_rad)
    np.testing.assert_array_equal(after_whole.pos_enu_m, after_split.pos_enu_m)


def test_the_cases_cover_acceptance_refusal_and_another_target() -> None:
    outcomes = set()
    for case in _CASES.values():
        endpoint = _endpoint()
        endpoint.receive("gcs", _frame(*case))
        counters = endpoint.counters
        outcomes.add(
            (counters.rejected_setpoints, counters.wrong_target, endpoint.last_setpoint_time_boot_ms)
        )
    assert outcomes == {(0, 0, 4260), (1, 0, None), (0, 1, None)}
