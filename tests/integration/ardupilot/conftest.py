"""Fixtures for the tests that fly ArduPilot's Copter SITL firmware (tests/support/ardupilot.py).

``arducopter`` skips the test, naming the path and ``SWARM_GCS_ARDUCOPTER``, when the binary is
absent; ``ardupilot_swarm`` starts instances and stops every one at the end of the test, whether
it passed, failed or was interrupted.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from tests.support.ardupilot import ArduPilotSwarm, InstanceSpec, require_arducopter


@pytest.fixture(scope="session")
def arducopter() -> Path:
    """The ArduCopter SITL binary, or a skip saying where it was looked for."""
    return require_arducopter()


@pytest.fixture
def ardupilot_swarm(arducopter: Path) -> Iterator[Callable[..., ArduPilotSwarm]]:
    """``start(specs, **ArduPilotSwarm options) -> ArduPilotSwarm``, started; all stopped at teardown."""
    started: list[ArduPilotSwarm] = []

    def start(specs: Sequence[InstanceSpec], **options: Any) -> ArduPilotSwarm:
        swarm = ArduPilotSwarm(specs, binary=arducopter, **options)
        started.append(swarm)
        swarm.start()
        return swarm

    try:
        yield start
    finally:
        for swarm in started:
            swarm.stop()
