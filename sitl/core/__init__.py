"""Pure numerical core of the simulator: dynamics, mixer, autopilot, wind and world.

The public entry point is :class:`Fleet`; see ``docs/ARCHITECTURE.md`` for the contract.
"""

from sitl.core.events import CommandOutcome, EventKind, FleetEvent, MavResult, Severity
from sitl.core.fleet import Fleet
from sitl.core.params import ParamError, SimParams
from sitl.core.telemetry import FleetTelemetry, LandedState

__all__ = [
    "CommandOutcome",
    "EventKind",
    "Fleet",
    "FleetEvent",
    "FleetTelemetry",
    "LandedState",
    "MavResult",
    "ParamError",
    "Severity",
    "SimParams",
]
