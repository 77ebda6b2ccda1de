"""What the SITL core tells its shell: command outcomes (for COMMAND_ACK) and events (STATUSTEXT).

Plain data, so the endpoint decides how to encode them: ``MavResult`` has MAV_RESULT's numbers
and ``Severity`` MAV_SEVERITY's, so both go on the wire as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum


class MavResult(IntEnum):
    """MAV_RESULT values a command can end with."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


@dataclass(frozen=True)
class CommandOutcome:
    """The result of one command, with the reason when it was not accepted.

    Attributes:
        result: the MAV_RESULT to acknowledge with.
        reason: a sentence for the operator (empty when accepted), e.g. for a STATUSTEXT.
    """

    result: MavResult
    reason: str = ""

    @property
    def accepted(self) -> bool:
        """True when the command was carried out."""
        return self.result is MavResult.ACCEPTED


ACCEPTED = CommandOutcome(MavResult.ACCEPTED)


def denied(reason: str) -> CommandOutcome:
    """A refusal that will not change by retrying (wrong state for the command, bad value)."""
    return CommandOutcome(MavResult.DENIED, reason)


def unsupported(reason: str) -> CommandOutcome:
    """A command or mode the SITL does not implement."""
    return CommandOutcome(MavResult.UNSUPPORTED, reason)


class Severity(IntEnum):
    """MAV_SEVERITY values used by events."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6


class EventKind(Enum):
    """What happened, for code that reacts to events (the text is for people).

    DISARMED is sent when the autopilot disarms by itself (after a touchdown in LAND or RTL), not
    for a commanded disarm, whose caller knows; MODE likewise only for autonomous mode changes.
    """

    CRASH = "crash"
    LANDED = "landed"
    DISARMED = "disarmed"
    FAILSAFE = "failsafe"
    MODE = "mode"
    TAKEOFF_DONE = "takeoff_done"


@dataclass(frozen=True)
class FleetEvent:
    """Something a vehicle reports once, when it happens.

    Attributes:
        index: the vehicle's 0-based index (system id − 1).
        kind: what happened.
        severity: how the STATUSTEXT should be flagged.
        text: a short human-readable sentence (at most 50 characters fit one STATUSTEXT).
        t_us: simulated time at which it happened, µs.
    """

    index: int
    kind: EventKind
    severity: Severity
    text: str
    t_us: int
