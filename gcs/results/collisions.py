"""Which of a vehicle's STATUSTEXT reports are collisions: its own word for it, or a hard touchdown.

Two rules, both on what the autopilot (or simulator) said, never on what the GCS believed:

* the words "crash", "collision" or "collided": "Crash: hit an obstacle", "Crash: collided with
  vehicle 3" (our SITL), "Crash: Disarming" (ArduPilot); not "crashed: no mode change", the
  refusal of a command to a vehicle that already crashed;
* ArduPilot SITL's "SIM Hit ground at X m/s", which its simulator says at every touchdown with
  the speed straight down: a collision when X is above the mission's
  ``safety.max_touchdown_speed_mps`` (a landing at 0.5 m/s is not one, a fall at 2.4 m/s is).
"""

from __future__ import annotations

import re

_COLLISION_WORDS = re.compile(r"\b(crash|collision|collided)\b", re.IGNORECASE)
_HIT_GROUND = re.compile(r"\bSIM Hit ground at ([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?) m/s")


def touchdown_speed_mps(text: str) -> float | None:
    """The speed of a "SIM Hit ground at X m/s" report, or None for any other text."""
    match = _HIT_GROUND.search(text)
    return None if match is None else abs(float(match.group(1)))


def is_collision(text: str, max_touchdown_speed_mps: float) -> bool:
    """Whether a STATUSTEXT reports a collision (module docstring)."""
    speed = touchdown_speed_mps(text)
    if speed is not None:
        return speed > max_touchdown_speed_mps
    return _COLLISION_WORDS.search(text) is not None
