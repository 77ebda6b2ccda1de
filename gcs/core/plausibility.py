"""What telemetry can be true of a multirotor: the checks that drop a corrupted or forged sample
before the GCS flies on it.

A vehicle's telemetry is input from a radio: a NaN position raised ``CodecError`` deep inside the
agent's state publishing and left the vehicle armed in the air, and telemetry claiming 1e30 m kept
the GCS commanding full tilt for 22 s while the vehicle flew 284 m out of its geofence. These
functions judge one sample against what physics allows; the vehicle view
(:mod:`gcs.vehicle.view`) drops what fails, counts it by kind, and keeps the reason for the
agent. Each returns None for a plausible sample, else a :class:`Problem`.

- **finite**: every position, velocity and attitude value a finite number;
- **bounds**: a position (mission frame, ENU metres) inside :class:`Bounds`: the mission's geofence
  (or the box of its starts and path) widened by :data:`PLAUSIBLE_MARGIN_M`, else the schema's
  world extent so widened. The margin lies beyond the geofence on purpose: a real vehicle leaving
  the fence must still be seen doing so (the in-flight geofence acts on it,
  :mod:`gcs.core.geofence`); to cross the margin band at :data:`MAX_SPEED_MPS` takes a second, 50
  samples at the default rate;
- **speed**: no faster than :data:`MAX_SPEED_MPS`, and no jump from the last accepted position
  larger than that speed allows over the time between their stamps, plus :data:`JUMP_SLACK_M`
  (an estimator's reset moves a real position by metres at once);
- **attitude**: roll and yaw within ±2π (either yaw convention, −π..π or 0..2π), pitch within
  ±π/2;
- **time**: a stream's stamps (``time_boot_ms``) never run backwards (:class:`StampGuard`), except
  after a reboot, which it accepts only once :data:`REBOOT_SAMPLES` consecutive samples agree on
  the new clock. The same rule undoes a forged stamp from the future: the genuine samples that
  then look old win back after as many samples. Where the samples' arrival times are known (real
  time: the swarm clock), a stamp may also not run ahead of them by more than
  :data:`AHEAD_SLACK_US` (an autopilot's clock runs at the swarm clock's rate, within its drift),
  so a forged future stamp is refused outright; in lockstep the simulator's stamps *are* the
  clock, and a forger who keeps sending future stamps keeps the genuine stream out (in the seeded
  fuzz of ``tests/integration/gcs/test_link_fuzz.py``, a forged future stamp every third step let
  the view take 10 % of the genuine samples in lockstep, 90 % in real time, the rest lost inside
  garbage): only MAVLink signing stops a forger who can inject frames.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

from protocols.world import MAX_EXTENT_M

MAX_SPEED_MPS = 100.0
"""No multirotor flies faster: twice what racing quadrotors reach (about 50 m/s), and well above
the fastest speed a mission may ask (30 m/s) in the strongest wind one may declare."""
JUMP_SLACK_M = 5.0
"""A position may jump this much beyond what the speed bound allows (an estimator reset)."""
PLAUSIBLE_MARGIN_M = 100.0
"""How far outside the mission's box a position is still believed (see the module docstring)."""
REBOOT_SAMPLES = 10
"""Consecutive samples, each later than the last, behind the stream's clock, that make a reboot
(a fifth of a second of LOCAL_POSITION_NED at 50 Hz)."""
AHEAD_SLACK_US = 1_000_000
"""How far a stamp may run ahead of its arrival time since the last accepted one (jitter, a burst
after a stall); far above a radio's, far below a forgery's useful lead."""
_ATTITUDE_LIMITS_RAD = (2.0 * math.pi, 0.5 * math.pi + 1e-3, 2.0 * math.pi)  # roll, pitch, yaw

Vector3 = tuple[float, float, float]
StampVerdict = Literal["ok", "backwards", "ahead", "reboot"]


@dataclass(frozen=True)
class Problem:
    """Why a sample was dropped.

    Attributes:
        kind: the counter it is counted under: ``non-finite``, ``out of bounds``, ``too fast``,
            ``jump``, ``attitude``, ``backwards``, ``ahead`` (and, from the view, ``foreign
            component``, ``bad coordinates``).
        detail: one sentence fragment with the value, for a log or an error message.
    """

    kind: str
    detail: str


@dataclass(frozen=True)
class Bounds:
    """An axis-aligned box, mission-frame ENU metres (``min_m`` below ``max_m`` on every axis)."""

    min_m: Vector3
    max_m: Vector3

    @classmethod
    def around(cls, points_m: Iterable[Sequence[float]], margin_m: float = PLAUSIBLE_MARGIN_M) -> Bounds:
        """The box of ``points_m`` widened by ``margin_m`` on every side."""
        points = [tuple(float(c) for c in p) for p in points_m]
        if not points:
            raise ValueError("Bounds.around needs at least one point")
        low = tuple(min(p[i] for p in points) - margin_m for i in range(3))
        high = tuple(max(p[i] for p in points) + margin_m for i in range(3))
        return cls(low, high)  # type: ignore[arg-type]

    def contains(self, point_m: Sequence[float]) -> bool:
        """True when the point is inside the box (boundary included)."""
        return all(lo <= p <= hi for lo, p, hi in zip(self.min_m, point_m, self.max_m, strict=True))


WORLD_BOUNDS = Bounds.around([(-MAX_EXTENT_M,) * 3, (MAX_EXTENT_M,) * 3])
"""Where any mission's vehicles may be: the schema's coordinate limit, widened by the margin."""


def _first_not_finite(name: str, values: Sequence[float]) -> Problem | None:
    for axis, value in zip("xyz", values, strict=True):
        if not math.isfinite(value):
            return Problem("non-finite", f"{name} {axis} is {value}")
    return None


def position_problem(
    pos_enu_m: Vector3, vel_enu_mps: Vector3, bounds: Bounds = WORLD_BOUNDS
) -> Problem | None:
    """A position sample that cannot be true: not finite, outside ``bounds``, or too fast."""
    problem = _first_not_finite("position (ENU)", pos_enu_m) or _first_not_finite(
        "velocity (ENU)", vel_enu_mps
    )
    if problem is not None:
        return problem
    if not bounds.contains(pos_enu_m):
        shown = ", ".join(f"{c:.6g}" for c in pos_enu_m)
        return Problem(
            "out of bounds",
            f"position ({shown}) m is outside the plausible box {bounds.min_m}..{bounds.max_m}",
        )
    speed = math.hypot(*vel_enu_mps)
    if speed > MAX_SPEED_MPS:
        return Problem("too fast", f"speed {speed:.6g} m/s is above {MAX_SPEED_MPS:g} m/s")
    return None


def jump_problem(pos_enu_m: Vector3, last_pos_enu_m: Vector3, dt_s: float) -> Problem | None:
    """A position farther from the last accepted one than :data:`MAX_SPEED_MPS` allows in ``dt_s``
    (seconds between their stamps, at least 0), plus :data:`JUMP_SLACK_M`."""
    moved = math.dist(pos_enu_m, last_pos_enu_m)
    allowed = MAX_SPEED_MPS * max(dt_s, 0.0) + JUMP_SLACK_M
    if moved > allowed:
        return Problem("jump", f"position moved {moved:.6g} m in {dt_s:g} s (at most {allowed:g} m)")
    return None


def attitude_problem(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Problem | None:
    """An attitude (MAVLink ATTITUDE's NED Euler angles) that is not finite or out of range."""
    for name, value, limit in zip(
        ("roll", "pitch", "yaw"), (roll_rad, pitch_rad, yaw_rad), _ATTITUDE_LIMITS_RAD, strict=True
    ):
        if not math.isfinite(value):
            return Problem("non-finite", f"attitude {name} is {value}")
        if abs(value) > limit:
            return Problem("attitude", f"attitude {name} {value:.6g} rad is beyond ±{limit:.4g} rad")
    return None


class StampGuard:
    """The clock of one telemetry stream: stamps that run backwards (or ahead of their arrival) are
    refused, except a reboot.

    :meth:`judge` says what a stamp is; :meth:`commit` takes a stamp whose sample was accepted.
    A stamp behind the stream's clock is ``backwards``, unless it is the :data:`REBOOT_SAMPLES`-th
    consecutive one behind it, each later than the one before: then ``reboot`` (the stream's
    clock restarts from it at its commit). With arrival times (microseconds of any steady clock
    at the stamps' rate), a stamp further ahead of the last accepted one than its arrival is, by
    more than :data:`AHEAD_SLACK_US`, is ``ahead``.
    """

    def __init__(self) -> None:
        self.last_ms: int | None = None
        self._last_arrival_us: int | None = None
        self._behind_ms: int | None = None  # the newest stamp of a run of stamps behind last_ms
        self._behind_count = 0

    def judge(self, stamp_ms: int, arrival_us: int | None = None) -> StampVerdict:
        """What ``stamp_ms``, arrived at ``arrival_us`` (None: unknown), is to this stream (it counts
        towards a reboot when behind)."""
        last = self.last_ms
        if last is None:
            return "ok"
        if stamp_ms >= last:
            since_us = (
                None
                if arrival_us is None or self._last_arrival_us is None
                else arrival_us - self._last_arrival_us
            )
            if since_us is not None and (stamp_ms - last) * 1000 > since_us + AHEAD_SLACK_US:
                return "ahead"
            return "ok"
        if self._behind_ms is not None and stamp_ms > self._behind_ms:
            self._behind_count += 1
        else:
            self._behind_count = 1
        self._behind_ms = stamp_ms
        return "reboot" if self._behind_count >= REBOOT_SAMPLES else "backwards"

    def commit(self, stamp_ms: int, arrival_us: int | None = None) -> None:
        """The sample stamped ``stamp_ms`` (arrived at ``arrival_us``) was taken: the stream's clock
        is there now."""
        self.last_ms, self._last_arrival_us = stamp_ms, arrival_us
        self._behind_ms, self._behind_count = None, 0


def stamp_problem(stream: str, verdict: StampVerdict, stamp_ms: int, last_ms: int | None) -> Problem | None:
    """The problem of a stamp refused as ``backwards`` or ``ahead`` (None for the others)."""
    if verdict == "backwards":
        return Problem(
            "backwards", f"{stream} time_boot_ms {stamp_ms} is behind {last_ms}: a reboot or a forgery"
        )
    if verdict == "ahead":
        return Problem("ahead", f"{stream} time_boot_ms {stamp_ms} runs ahead of its arrival since {last_ms}")
    return None
