"""What the MAVLink shell needs from ``sitl.core.fleet.Fleet`` (ARCHITECTURE.md), as a Protocol.

The shell types against this Protocol rather than the class, so tests can drive the endpoint with
a small double, and the one place that turns a ``CommandOutcome`` into a MAV_RESULT is here.
"""

from __future__ import annotations

from typing import Any, Protocol

from numpy.typing import ArrayLike

from protocols.mavlink_profile import CopterMode
from sitl.core.events import CommandOutcome, FleetEvent


class FleetLike(Protocol):
    """The ``Fleet`` contract as used by the endpoint and the simulator."""

    time_us: int
    count: int

    @property
    def start_pos_enu_m(self) -> Any:
        """(N, 3) where each vehicle started, ENU metres (its home)."""
        ...

    def step(self, duration_us: int) -> list[FleetEvent]:
        """Advance by whole physics steps; returns the events that happened."""
        ...

    def arm(self, i: int) -> CommandOutcome:
        """Arm vehicle ``i``."""
        ...

    def disarm(self, i: int, force: bool = False) -> CommandOutcome:
        """Disarm vehicle ``i`` (``force`` also in flight)."""
        ...

    def set_mode(self, i: int, mode: CopterMode) -> CommandOutcome:
        """Switch vehicle ``i`` to ``mode``."""
        ...

    def takeoff(self, i: int, altitude_m: float) -> CommandOutcome:
        """Take vehicle ``i`` off to ``altitude_m`` above home."""
        ...

    def land(self, i: int) -> CommandOutcome:
        """Land vehicle ``i``."""
        ...

    def set_attitude_target(
        self, i: int, euler_rad: ArrayLike | None, thrust_normalised: float | None
    ) -> CommandOutcome:
        """Set the paper-frame attitude (3 angles, rad) and 0..1 thrust (None keeps the previous one)."""
        ...

    def telemetry(self) -> Any:
        """A FleetTelemetry: arrays over all vehicles."""
        ...

    def offboard_active(self) -> Any:
        """(N,) flags: armed, GUIDED and following setpoints now."""
        ...

    def param_names(self) -> list[str]:
        """Every MAVLink parameter name, in index order."""
        ...

    def get_param(self, name: str) -> float:
        """A parameter's value."""
        ...

    def set_param(self, name: str, value: float) -> float:
        """Set a parameter; returns the value now in force; raises ValueError when refused."""
        ...


def outcome_result(outcome: CommandOutcome) -> tuple[int, str]:
    """A ``CommandOutcome`` as ``(MAV_RESULT, reason)``; the reason is empty when accepted."""
    return int(outcome.result), outcome.reason
