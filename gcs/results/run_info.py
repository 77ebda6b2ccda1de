"""What the supervisor says about a run's logs (``run.json``) and how its agents ended (``outcomes.json``).

The logs alone do not say which clock stamps them or which frame their positions are in: the
built-in SITL in lockstep puts every vehicle on one clock and LOCAL_POSITION_NED in the mission
frame, a real autopilot does neither (its ``time_boot_ms`` runs from its own boot, its
LOCAL_POSITION_NED from its own EKF origin). The supervisor writes ``run.json`` at the start of a
run to say which, and :mod:`gcs.results.report` reads the logs accordingly:

```
{"schema": 1,
 "clock": "vehicle" | "gcs",
 "tlog_minus_swarm_us": int | null,
 "swarm_rate": float,
 "positions": "local" | "global",
 "origin": {"lat_deg": float, "lon_deg": float, "alt_m": float} | null,
 "energy": "rotor_pwm" | null,
 "autopilots": {"<sysid>": "ardupilot" | "px4" | "builtin_sitl"}}
```

* ``clock``: ``vehicle``, every vehicle stamps with one shared clock and ``epochs.jsonl``'s
  ``time_us`` are that clock (the built-in SITL); ``gcs``, ``epochs.jsonl``'s ``time_us`` are the
  GCS's swarm clock, and a tlog record's stamp minus ``tlog_minus_swarm_us`` (required then),
  times ``swarm_rate`` (the mission's real-time speed-up: the swarm clock runs that much faster
  than the wall clock; 1 when absent), is swarm time, from which each vehicle's own clock is
  placed on it (:mod:`gcs.results.clock_fit`).
* ``positions``: ``local``, LOCAL_POSITION_NED is in the mission frame; ``global``, positions come
  from GLOBAL_POSITION_INT through ``origin`` (required then), the WGS84 point of the mission
  frame's (0, 0, 0) with its altitude on the same datum as GLOBAL_POSITION_INT's ``alt`` (AMSL).
* ``energy``: ``rotor_pwm``, SERVO_OUTPUT_RAW is the built-in SITL's PWM ``1000 + 1000·ω/ω_max``;
  null, the PWM-to-thrust mapping is unknown and energy is not computed.
* ``autopilots``: what flies each vehicle, for the report.

A run directory without ``run.json`` (written before it existed) reads as :data:`BUILTIN_LOCKSTEP`.

``outcomes.json``, written by the supervisor at the end: ``{"<sysid>": {"status": str, "reason":
str, "landed": bool}}`` (statuses as ``gcs.agents.agent.AgentOutcome``'s); ``metrics.json`` carries
it as ``agents``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol, TypeVar, get_args

from gcs.results.files import write_text_atomic
from protocols.errors import UserError
from protocols.frames import GeoPoint

RUN_INFO_FILENAME = "run.json"
OUTCOMES_FILENAME = "outcomes.json"
RUN_INFO_SCHEMA = 1

Clock = Literal["vehicle", "gcs"]
Positions = Literal["local", "global"]
Energy = Literal["rotor_pwm"]
Autopilot = Literal["ardupilot", "px4", "builtin_sitl"]
_T = TypeVar("_T")


def _one_of(name: str, value: object, allowed: tuple[object, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name} is {value!r}, not one of {', '.join(json.dumps(a) for a in allowed)}")


@dataclass(frozen=True)
class RunInfo:
    """The contents of ``run.json`` (see the module docstring); invalid combinations raise ValueError.

    Attributes:
        clock: which clock stamps the vehicles' times and ``epochs.jsonl``.
        tlog_minus_swarm_us: tlog record stamp minus swarm time, microseconds (``clock="gcs"`` only),
            at ``swarm_rate`` 1; in general swarm = (stamp - tlog_minus_swarm_us) * swarm_rate.
        swarm_rate: swarm-clock seconds per wall-clock second.
        positions: where the mission-frame positions come from.
        origin: the mission frame's WGS84 origin (``positions="global"`` only).
        energy: the PWM-to-thrust mapping of SERVO_OUTPUT_RAW, or None where it is unknown.
        autopilots: the autopilot of each vehicle by system id.
    """

    clock: Clock = "vehicle"
    tlog_minus_swarm_us: int | None = None
    swarm_rate: float = 1.0
    positions: Positions = "local"
    origin: GeoPoint | None = None
    energy: Energy | None = "rotor_pwm"
    autopilots: Mapping[int, Autopilot] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _one_of("clock", self.clock, get_args(Clock))
        _one_of("positions", self.positions, get_args(Positions))
        _one_of("energy", self.energy, (*get_args(Energy), None))
        for sysid, kind in self.autopilots.items():
            _one_of(f"autopilots.{sysid}", kind, get_args(Autopilot))
        if (self.clock == "gcs") != (self.tlog_minus_swarm_us is not None):
            raise ValueError('tlog_minus_swarm_us must be an integer when clock is "gcs", and null otherwise')
        if not self.swarm_rate > 0.0:
            raise ValueError(f"swarm_rate is {self.swarm_rate!r}, not a positive number")
        if (self.positions == "global") != (self.origin is not None):
            raise ValueError('origin must be given when positions is "global", and null otherwise')


BUILTIN_LOCKSTEP = RunInfo()
"""A run without ``run.json``: one shared vehicle clock, LOCAL_POSITION_NED in the mission frame."""


@dataclass(frozen=True)
class AgentResult:
    """How one agent's flight ended, as ``outcomes.json`` records it.

    Attributes:
        status: ``landed``, ``aborted``, ``neighbour_lost``, ``link_lost``, ``held`` or ``failed``.
        reason: the agent's one-sentence account.
        landed: the vehicle was seen disarmed on the ground at the end.
    """

    status: str
    reason: str
    landed: bool


class _Outcome(Protocol):
    """What :func:`write_outcomes` needs of an outcome (``gcs.agents.agent.AgentOutcome`` has it)."""

    @property
    def status(self) -> str: ...
    @property
    def reason(self) -> str: ...
    @property
    def landed(self) -> bool: ...


def _write_json(path: Path, document: object) -> Path:
    """Write a document whole (:mod:`gcs.results.files`; raises its ``ResultWriteError``)."""
    return write_text_atomic(path, json.dumps(document, indent=2, sort_keys=True) + "\n")


def _read_json(path: Path) -> object:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise UserError(f"{path}: not a readable JSON file ({error}).") from None


def write_run_info(run_dir: str | Path, info: RunInfo) -> Path:
    """Write ``run.json`` into the run directory (created if needed); returns its path."""
    directory = Path(run_dir)
    directory.mkdir(parents=True, exist_ok=True)
    origin = info.origin
    return _write_json(
        directory / RUN_INFO_FILENAME,
        {
            "schema": RUN_INFO_SCHEMA,
            "clock": info.clock,
            "tlog_minus_swarm_us": info.tlog_minus_swarm_us,
            "swarm_rate": info.swarm_rate,
            "positions": info.positions,
            "origin": None
            if origin is None
            else {"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m},
            "energy": info.energy,
            "autopilots": {str(sysid): kind for sysid, kind in sorted(info.autopilots.items())},
        },
    )


def _exact_keys(document: object, where: str, required: set[str]) -> dict:
    if not isinstance(document, dict):
        raise ValueError(f"{where} must be a JSON object")
    missing, unknown = required - set(document), set(document) - required
    if missing or unknown:
        parts = [
            f"{name} keys {sorted(keys)}"
            for name, keys in (("missing", missing), ("unknown", unknown))
            if keys
        ]
        raise ValueError(f"{where} has {' and '.join(parts)}")
    return document


def _checked(value: object, kind: type, where: str) -> object:
    """``value`` when it is a ``kind`` (JSON's true and false are not numbers), else ValueError."""
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise ValueError(f"{where} is {json.dumps(value)}, not {_KIND_NAMES[kind]}")
    return value


_KIND_NAMES = {
    int: "an integer",
    float: "a number",
    str: "a string",
    bool: "true or false",
    dict: "an object",
}


def _number(value: object, where: str) -> float:
    return float(_checked(value, int, where) if isinstance(value, int) else _checked(value, float, where))


def _sysid(key: str, where: str) -> int:
    if not key.isdigit() or not 1 <= int(key) <= 255:
        raise ValueError(f"{where} key {key!r} is not a system id (1 to 255)")
    return int(key)


def _origin(value: object) -> GeoPoint | None:
    if value is None:
        return None
    point = _exact_keys(value, "origin", {"lat_deg", "lon_deg", "alt_m"})
    lat, lon, alt = (_number(point[k], f"origin.{k}") for k in ("lat_deg", "lon_deg", "alt_m"))
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError(f"origin ({lat}, {lon}) is not a latitude and longitude in degrees")
    return GeoPoint(lat, lon, alt)


def _run_info(document: object) -> RunInfo:
    keys = {"schema", "clock", "tlog_minus_swarm_us", "positions", "origin", "energy", "autopilots"}
    if isinstance(document, dict) and "swarm_rate" in document:
        keys.add("swarm_rate")
    values = _exact_keys(document, "the document", keys)
    if values["schema"] != RUN_INFO_SCHEMA:
        raise ValueError(f"schema is {values['schema']!r}; this GCS reads schema {RUN_INFO_SCHEMA}")
    offset = values["tlog_minus_swarm_us"]
    autopilots = _checked(values["autopilots"], dict, "autopilots")
    return RunInfo(
        clock=values["clock"],
        tlog_minus_swarm_us=None if offset is None else int(_checked(offset, int, "tlog_minus_swarm_us")),
        swarm_rate=_number(values.get("swarm_rate", 1.0), "swarm_rate"),
        positions=values["positions"],
        origin=_origin(values["origin"]),
        energy=values["energy"],
        autopilots={_sysid(k, "autopilots"): v for k, v in autopilots.items()},
    )


def _parsed(path: Path, parse: Callable[[object], _T], what: str) -> _T:
    try:
        return parse(_read_json(path))
    except ValueError as error:
        raise UserError(f"{path}: not a valid {what}: {error}.") from None


def read_run_info(run_dir: str | Path) -> RunInfo:
    """The run's ``run.json``, or :data:`BUILTIN_LOCKSTEP` when it has none.

    Raises:
        UserError: the file is not JSON or not the documented object, naming the file and field.
    """
    path = Path(run_dir) / RUN_INFO_FILENAME
    if not path.is_file():
        return BUILTIN_LOCKSTEP
    return _parsed(path, _run_info, f"{RUN_INFO_FILENAME} (see gcs/results/run_info.py)")


def write_outcomes(run_dir: str | Path, outcomes: Mapping[int, _Outcome]) -> Path:
    """Write ``outcomes.json``: each agent's status, reason and whether it landed, by system id."""
    return _write_json(
        Path(run_dir) / OUTCOMES_FILENAME,
        {
            str(sysid): {"status": o.status, "reason": o.reason, "landed": bool(o.landed)}
            for sysid, o in sorted(outcomes.items())
        },
    )


def _outcomes(document: object) -> dict[int, AgentResult]:
    if not isinstance(document, dict):
        raise ValueError("the document must be a JSON object by system id")
    results = {}
    for key, value in document.items():
        where = f"agent {key}"
        record = _exact_keys(value, where, {"status", "reason", "landed"})
        results[_sysid(key, "the document")] = AgentResult(
            status=str(_checked(record["status"], str, f"{where}.status")),
            reason=str(_checked(record["reason"], str, f"{where}.reason")),
            landed=bool(_checked(record["landed"], bool, f"{where}.landed")),
        )
    return dict(sorted(results.items()))


def read_outcomes(run_dir: str | Path) -> dict[int, AgentResult] | None:
    """The run's ``outcomes.json`` by system id, or None when it has none (the run did not end cleanly).

    Raises:
        UserError: the file is not JSON or not the documented object, naming the file and field.
    """
    path = Path(run_dir) / OUTCOMES_FILENAME
    if not path.is_file():
        return None
    return _parsed(path, _outcomes, OUTCOMES_FILENAME)
