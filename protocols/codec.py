"""Binary payloads of the neighbour channel: a neighbour's state every step, formation epochs,
standing positions, and (for agents the supervisor did not start) each agent's closing report and
the supervisor's land request.

Every payload starts with two bytes, the codec version (:data:`VERSION`) and the message type
(:class:`MessageType`), so that a receiver can reject what it does not understand instead of
misreading it. All integers are little-endian and unsigned; all reals are IEEE float64, so a
state crosses the channel bit for bit (agents in separate processes compute exactly what agents in
one process compute). Frames and units are the mission's: ENU metres, m/s, m/s², the paper's Euler
angles ``[φ, θ, ψ]`` in radians (ψ = 0 faces east), collective thrust in newtons, simulated time
in integer microseconds.

Decoding never trusts its input: a wrong version, type or length, a NaN or infinite number, an
unknown enum value or flag bit, a duplicated key or invalid UTF-8 raise :class:`CodecError` with a
message naming the problem, and nothing else escapes (random bytes included).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag
from typing import TypeVar

VERSION = 1

Vector3 = tuple[float, float, float]

_HEADER = struct.Struct("<BB")
# seq u32, t_us u64, sysid u8, pos/vel/acc/euler 12 × f64, thrust f64, role u8, team u8,
# formation epoch u32, flags u16.
_STATE_BODY = struct.Struct("<IQB13dBBIH")
_EPOCH_FIXED = struct.Struct("<IQ")  # epoch u32, switch_t_us u64
_U8 = struct.Struct("<B")
_U16 = struct.Struct("<H")
_PAIR_U8 = struct.Struct("<BB")
_OFFSET = struct.Struct("<B3d")
_POINT = struct.Struct("<3d")
_STAND_BODY = struct.Struct("<B3d")  # sysid u8, lat_deg, lon_deg, alt_m f64

MAX_U8 = 0xFF
MAX_U16 = 0xFFFF
MAX_U32 = 0xFFFF_FFFF
MAX_U64 = 0xFFFF_FFFF_FFFF_FFFF

_E = TypeVar("_E", bound=IntEnum)


class CodecError(ValueError):
    """A payload that cannot be decoded, or a value that cannot be encoded; the message says why."""


class MessageType(IntEnum):
    """The second byte of every payload."""

    STATE = 1
    EPOCH = 2
    STAND = 3
    REPORT = 4
    LAND = 5


class Role(IntEnum):
    """A vehicle's role in its team (0 is left invalid so that a zeroed payload is rejected)."""

    LEADER = 1
    FOLLOWER = 2


class StateFlags(IntFlag):
    """Status bits a vehicle's agent reports with its state; undefined bits are rejected."""

    NONE = 0
    ARMED = 1  # motors armed
    OFFBOARD = 2  # in the offboard (GUIDED) mode and following our setpoints
    AIRBORNE = 4  # off the ground
    FAILSAFE = 8  # the autopilot's own failsafe has taken over
    LINK_LOST = 16  # the agent has lost its MAVLink link to the vehicle
    CRASHED = 32  # the vehicle has hit something or the ground too fast
    HOLDING = 64  # holding position (e.g. no feasible path); not following the formation


_KNOWN_FLAGS = int(
    StateFlags.ARMED
    | StateFlags.OFFBOARD
    | StateFlags.AIRBORNE
    | StateFlags.FAILSAFE
    | StateFlags.LINK_LOST
    | StateFlags.CRASHED
    | StateFlags.HOLDING
)


_ROLES = {int(role): role for role in Role}
_FLAG_VALUES = {bits: StateFlags(bits) for bits in range(_KNOWN_FLAGS + 1)}


def _uint(name: str, value: object, maximum: int, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not minimum <= value <= maximum:
        raise CodecError(f"{name} must be an integer in {minimum}..{maximum}, got {value!r}")
    return value


def _sysid(name: str, value: object) -> int:
    return _uint(name, value, MAX_U8, minimum=1)


def _real(name: str, value: object) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise CodecError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(number):
        raise CodecError(f"{name} is {number}, not a finite number")
    return number


def _vector3(name: str, value: Iterable[object]) -> Vector3:
    try:
        items = tuple(value)
    except TypeError:
        raise CodecError(f"{name} must be three numbers, got {value!r}") from None
    if len(items) != 3:
        raise CodecError(f"{name} must be three numbers, got {len(items)}")
    x, y, z = (_real(f"{name}[{i}]", item) for i, item in enumerate(items))
    return (x, y, z)


def _enum(name: str, enum: type[_E], value: object) -> _E:
    try:
        return enum(value)
    except ValueError:
        raise CodecError(f"{name} has unknown value {value!r}") from None


def _flags(value: object) -> StateFlags:
    bits = _uint("flags", value, MAX_U16)
    if bits & ~_KNOWN_FLAGS:
        raise CodecError(f"flags has unknown bits 0x{bits & ~_KNOWN_FLAGS:04x}")
    return StateFlags(bits)


@dataclass(frozen=True)
class NeighbourState:
    """What one vehicle's agent tells its neighbours each control step.

    Construction checks and normalises every field (vectors become tuples of floats, so numpy
    arrays may be passed), so an invalid state fails where it is made, not at a receiver.

    Attributes:
        seq: publication counter of the sender (wraps at 2³²), to spot gaps and restarts.
        t_us: simulated time of the step this state belongs to, microseconds.
        sysid: the sender's MAVLink system id (1..255).
        pos_enu_m: position, ENU metres in the mission frame.
        vel_enu_mps: velocity, ENU m/s.
        acc_enu_mps2: the acceleration the sender publishes for its downstream neighbours'
            feed-forward, ENU m/s²: its command plus its own wind estimate, or, from the relay
            depth out, the acceleration it fed forward itself
            (``gcs.core.consensus.passes_on_correction``).
        euler_rad: the paper's attitude ``[φ, θ, ψ]``, radians.
        thrust_n: collective thrust, newtons.
        role: leader or follower in its team.
        team: team number in the current formation epoch (0..255).
        formation_epoch: the epoch the sender is flying (0..2³²−1).
        flags: status bits.
    """

    seq: int
    t_us: int
    sysid: int
    pos_enu_m: Vector3
    vel_enu_mps: Vector3
    acc_enu_mps2: Vector3
    euler_rad: Vector3
    thrust_n: float
    role: Role
    team: int
    formation_epoch: int
    flags: StateFlags = StateFlags.NONE

    def __post_init__(self) -> None:
        # Each step publishes and decodes one of these per neighbour, so the common case (exact
        # types, in range, finite) is checked inline; anything else goes through the converters,
        # which normalise (numpy arrays, IntEnum) or raise naming the field.
        for name, minimum, maximum in _STATE_INTEGERS:
            value = getattr(self, name)
            if type(value) is not int or not minimum <= value <= maximum:
                object.__setattr__(self, name, _uint(name, value, maximum, minimum))
        for name in _STATE_VECTORS:
            value = getattr(self, name)
            if not _is_finite_vector3(value):
                object.__setattr__(self, name, _vector3(name, value))
        thrust = self.thrust_n
        if type(thrust) is not float or not math.isfinite(thrust):
            object.__setattr__(self, "thrust_n", _real("thrust_n", thrust))
        if type(self.role) is not Role:
            object.__setattr__(self, "role", _enum("role", Role, self.role))
        flags = self.flags
        if type(flags) is not StateFlags or int(flags) & ~_KNOWN_FLAGS:
            object.__setattr__(self, "flags", _flags(flags))


_STATE_INTEGERS = (
    ("seq", 0, MAX_U32),
    ("t_us", 0, MAX_U64),
    ("sysid", 1, MAX_U8),
    ("team", 0, MAX_U8),
    ("formation_epoch", 0, MAX_U32),
)
_STATE_VECTORS = ("pos_enu_m", "vel_enu_mps", "acc_enu_mps2", "euler_rad")


def _is_finite_vector3(value: object) -> bool:
    if type(value) is not tuple or len(value) != 3:
        return False
    x, y, z = value
    return (
        type(x) is float
        and type(y) is float
        and type(z) is float
        and math.isfinite(x)
        and math.isfinite(y)
        and math.isfinite(z)
    )


@dataclass(frozen=True)
class FormationEpoch:
    """A numbered formation (topology) that every agent adopts at ``switch_t_us``.

    Attributes:
        epoch: the epoch number; a higher number supersedes a lower one (0..2³²−1).
        formation: the formation's name in the mission file (UTF-8, at most 255 bytes).
        switch_t_us: simulated time at which the epoch takes effect, microseconds.
        team_of: team number of every vehicle, by system id.
        leader_of_team: the leader's system id of every team.
        offsets_enu_m: each vehicle's offset from its team leader in the formation frame, metres.
        edges: neighbour edges ``(i, j)`` between system ids: ``i`` listens to ``j``.
        team_waypoints_enu_m: the reference waypoints of each team's leader, ENU metres.
        cause: why the switch happened, for logs and metrics (UTF-8, at most 65535 bytes).
    """

    epoch: int
    formation: str
    switch_t_us: int
    team_of: Mapping[int, int]
    leader_of_team: Mapping[int, int]
    offsets_enu_m: Mapping[int, Vector3]
    edges: tuple[tuple[int, int], ...] = ()
    team_waypoints_enu_m: Mapping[int, tuple[Vector3, ...]] = field(default_factory=dict)
    cause: str = ""

    def __post_init__(self) -> None:
        _text("formation", self.formation, MAX_U8)
        _text("cause", self.cause, MAX_U16)
        team_of = {
            _sysid("team_of key", k): _uint(f"team_of[{k}]", v, MAX_U8) for k, v in self.team_of.items()
        }
        leaders = {
            _uint("leader_of_team key", k, MAX_U8): _sysid(f"leader_of_team[{k}]", v)
            for k, v in self.leader_of_team.items()
        }
        offsets = {
            _sysid("offsets_enu_m key", k): _vector3(f"offsets_enu_m[{k}]", v)
            for k, v in self.offsets_enu_m.items()
        }
        edges = []
        for index, edge in enumerate(self.edges):
            pair = tuple(edge)
            if len(pair) != 2:
                raise CodecError(f"edges[{index}] must be a pair of system ids, got {edge!r}")
            i, j = pair
            edges.append((_sysid(f"edges[{index}][0]", i), _sysid(f"edges[{index}][1]", j)))
            if i == j:
                raise CodecError(f"edges[{index}] is a self-loop on vehicle {i}")
        waypoints = {
            _uint("team_waypoints_enu_m key", team, MAX_U8): tuple(
                _vector3(f"team_waypoints_enu_m[{team}][{n}]", point) for n, point in enumerate(points)
            )
            for team, points in self.team_waypoints_enu_m.items()
        }
        for name, sizes in (("team_of", team_of), ("leader_of_team", leaders), ("offsets_enu_m", offsets)):
            _uint(f"number of {name} entries", len(sizes), MAX_U8)
        _uint("number of edges", len(edges), MAX_U16)
        _uint("number of teams with waypoints", len(waypoints), MAX_U8)
        for team, points in waypoints.items():
            _uint(f"number of team_waypoints_enu_m[{team}]", len(points), MAX_U16)
        object.__setattr__(self, "epoch", _uint("epoch", self.epoch, MAX_U32))
        object.__setattr__(self, "switch_t_us", _uint("switch_t_us", self.switch_t_us, MAX_U64))
        object.__setattr__(self, "team_of", team_of)
        object.__setattr__(self, "leader_of_team", leaders)
        object.__setattr__(self, "offsets_enu_m", offsets)
        object.__setattr__(self, "edges", tuple(edges))
        object.__setattr__(self, "team_waypoints_enu_m", waypoints)


def _text(name: str, value: object, max_bytes: int) -> bytes:
    if not isinstance(value, str):
        raise CodecError(f"{name} must be text, got {value!r}")
    try:
        data = value.encode("utf-8")
    except UnicodeEncodeError:
        raise CodecError(f"{name} is not encodable as UTF-8") from None
    if len(data) > max_bytes:
        raise CodecError(f"{name} is {len(data)} bytes of UTF-8, more than {max_bytes}")
    return data


STATE_SIZE = _HEADER.size + _STATE_BODY.size


def encode_state(state: NeighbourState) -> bytes:
    """The fixed-layout payload (:data:`STATE_SIZE` bytes) of a neighbour state."""
    return _HEADER.pack(VERSION, MessageType.STATE) + _STATE_BODY.pack(
        state.seq,
        state.t_us,
        state.sysid,
        *state.pos_enu_m,
        *state.vel_enu_mps,
        *state.acc_enu_mps2,
        *state.euler_rad,
        state.thrust_n,
        state.role,
        state.team,
        state.formation_epoch,
        state.flags,
    )


def _check_header(payload: bytes, expected: MessageType) -> None:
    if len(payload) < _HEADER.size:
        raise CodecError(f"payload of {len(payload)} bytes is shorter than the {_HEADER.size}-byte header")
    version, kind = _HEADER.unpack_from(payload)
    if version != VERSION:
        raise CodecError(f"codec version {version} is not the supported version {VERSION}")
    if kind != expected:
        known = {int(t): t.name for t in MessageType}
        raise CodecError(f"message type {known.get(kind, kind)} where {expected.name} was expected")


def decode_state(payload: bytes) -> NeighbourState:
    """Decode a neighbour-state payload, rejecting anything malformed with :class:`CodecError`."""
    payload = bytes(payload)
    _check_header(payload, MessageType.STATE)
    if len(payload) != STATE_SIZE:
        raise CodecError(f"state payload is {len(payload)} bytes, expected {STATE_SIZE}")
    fields = _STATE_BODY.unpack_from(payload, _HEADER.size)
    seq, t_us, sysid = fields[0:3]
    reals = fields[3:16]
    role_value, team, epoch, flag_value = fields[16:20]
    values = {
        "seq": seq,
        "t_us": t_us,
        "sysid": sysid,
        "pos_enu_m": reals[0:3],
        "vel_enu_mps": reals[3:6],
        "acc_enu_mps2": reals[6:9],
        "euler_rad": reals[9:12],
        "thrust_n": reals[12],
        "role": _ROLES.get(role_value, role_value),
        "team": team,
        "formation_epoch": epoch,
        "flags": _FLAG_VALUES.get(flag_value, flag_value),
    }
    if (
        sysid == 0
        or role_value not in _ROLES
        or flag_value not in _FLAG_VALUES
        or not all(map(math.isfinite, reals))
    ):
        return NeighbourState(**values)  # raises CodecError naming the field
    # struct yields exact ints (in range by their widths) and floats, and the checks above cover
    # the rest, so the constructor would only repeat them: build the frozen object directly (the
    # decoder runs once per neighbour per control step).
    state = object.__new__(NeighbourState)
    state.__dict__.update(values)
    return state


def encode_epoch(epoch: FormationEpoch) -> bytes:
    """The compact payload of a formation epoch: fixed fields, then length-prefixed sections.

    Layout after the header: epoch u32, switch_t_us u64; formation (u8 length + UTF-8); cause
    (u16 length + UTF-8); team_of (u8 count, then sysid u8 + team u8); leader_of_team (u8 count,
    then team u8 + sysid u8); offsets (u8 count, then sysid u8 + 3 f64); edges (u16 count, then
    two sysid u8); team waypoints (u8 count, then team u8, u16 count, 3 f64 each).
    """
    formation = _text("formation", epoch.formation, MAX_U8)
    cause = _text("cause", epoch.cause, MAX_U16)
    parts = [
        _HEADER.pack(VERSION, MessageType.EPOCH),
        _EPOCH_FIXED.pack(epoch.epoch, epoch.switch_t_us),
        _U8.pack(len(formation)),
        formation,
        _U16.pack(len(cause)),
        cause,
        _U8.pack(len(epoch.team_of)),
        *(_PAIR_U8.pack(sysid, team) for sysid, team in epoch.team_of.items()),
        _U8.pack(len(epoch.leader_of_team)),
        *(_PAIR_U8.pack(team, sysid) for team, sysid in epoch.leader_of_team.items()),
        _U8.pack(len(epoch.offsets_enu_m)),
        *(_OFFSET.pack(sysid, *offset) for sysid, offset in epoch.offsets_enu_m.items()),
        _U16.pack(len(epoch.edges)),
        *(_PAIR_U8.pack(i, j) for i, j in epoch.edges),
        _U8.pack(len(epoch.team_waypoints_enu_m)),
    ]
    for team, points in epoch.team_waypoints_enu_m.items():
        parts.append(_U8.pack(team) + _U16.pack(len(points)))
        parts.extend(_POINT.pack(*point) for point in points)
    return b"".join(parts)


class _Reader:
    """Reads consecutive fields of a payload, raising CodecError when it runs short."""

    def __init__(self, payload: bytes, offset: int, kind: str = "epoch") -> None:
        self._payload = payload
        self._offset = offset
        self._kind = kind

    def take(self, layout: struct.Struct, what: str) -> tuple:
        end = self._offset + layout.size
        if end > len(self._payload):
            raise CodecError(f"{self._kind} payload of {len(self._payload)} bytes ends inside {what}")
        values = layout.unpack_from(self._payload, self._offset)
        self._offset = end
        return values

    def text(self, length_layout: struct.Struct, what: str) -> str:
        (length,) = self.take(length_layout, f"the length of {what}")
        end = self._offset + length
        if end > len(self._payload):
            raise CodecError(f"{self._kind} payload of {len(self._payload)} bytes ends inside {what}")
        data = self._payload[self._offset : end]
        self._offset = end
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError:
            raise CodecError(f"{what} is not valid UTF-8") from None

    def finish(self) -> None:
        if self._offset != len(self._payload):
            raise CodecError(
                f"{self._kind} payload is {len(self._payload)} bytes, {len(self._payload) - self._offset} "
                "more than its sections hold"
            )


def _unique(pairs: Iterable[tuple[int, object]], what: str) -> dict:
    result: dict = {}
    for key, value in pairs:
        if key in result:
            raise CodecError(f"{what} lists {key} twice")
        result[key] = value
    return result


def decode_epoch(payload: bytes) -> FormationEpoch:
    """Decode a formation-epoch payload, rejecting anything malformed with :class:`CodecError`."""
    payload = bytes(payload)
    _check_header(payload, MessageType.EPOCH)
    reader = _Reader(payload, _HEADER.size)
    number, switch_t_us = reader.take(_EPOCH_FIXED, "the epoch number and switch time")
    formation = reader.text(_U8, "the formation name")
    cause = reader.text(_U16, "the cause")
    (count,) = reader.take(_U8, "the team_of count")
    team_of = _unique((reader.take(_PAIR_U8, "team_of") for _ in range(count)), "team_of")
    (count,) = reader.take(_U8, "the leader_of_team count")
    leaders = _unique((reader.take(_PAIR_U8, "leader_of_team") for _ in range(count)), "leader_of_team")
    (count,) = reader.take(_U8, "the offsets count")
    offsets = _unique(
        ((row[0], row[1:]) for row in (reader.take(_OFFSET, "offsets_enu_m") for _ in range(count))),
        "offsets_enu_m",
    )
    (count,) = reader.take(_U16, "the edges count")
    edges = tuple(reader.take(_PAIR_U8, "edges") for _ in range(count))
    (count,) = reader.take(_U8, "the team waypoints count")
    waypoint_rows = []
    for _ in range(count):
        (team,) = reader.take(_U8, "a team waypoints team")
        (points,) = reader.take(_U16, "a team waypoints count")
        waypoint_rows.append(
            (team, tuple(reader.take(_POINT, "team_waypoints_enu_m") for _ in range(points)))
        )
    waypoints = _unique(waypoint_rows, "team_waypoints_enu_m")
    reader.finish()
    return FormationEpoch(
        epoch=number,
        formation=formation,
        switch_t_us=switch_t_us,
        team_of=team_of,
        leader_of_team=leaders,
        offsets_enu_m=offsets,
        edges=edges,
        team_waypoints_enu_m=waypoints,
        cause=cause,
    )


@dataclass(frozen=True)
class StandingPosition:
    """Where a vehicle stands before the flight, as its autopilot reports it (GLOBAL_POSITION_INT).

    The first leader's is the default anchor of the mission frame: that point minus its start
    position is the frame's origin, so every agent computes the same origin from it.

    Attributes:
        sysid: the vehicle.
        lat_deg, lon_deg: degrees.
        alt_m: metres above mean sea level.
    """

    sysid: int
    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        _sysid("sysid", self.sysid)
        for name in ("lat_deg", "lon_deg", "alt_m"):
            _real(name, getattr(self, name))
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise CodecError(
                f"standing position ({self.lat_deg}, {self.lon_deg}) is not a latitude and longitude"
            )


def encode_stand(stand: StandingPosition) -> bytes:
    """The payload of a standing position."""
    return _HEADER.pack(VERSION, MessageType.STAND) + _STAND_BODY.pack(
        stand.sysid, stand.lat_deg, stand.lon_deg, stand.alt_m
    )


def decode_stand(payload: bytes) -> StandingPosition:
    """Decode a standing position (raises :class:`CodecError` on anything malformed)."""
    _check_header(payload, MessageType.STAND)
    body = payload[_HEADER.size :]
    if len(body) != _STAND_BODY.size:
        raise CodecError(
            f"a standing position has {_STAND_BODY.size} bytes after the header, not {len(body)}"
        )
    return StandingPosition(*_STAND_BODY.unpack(body))


_REPORT_FIXED = struct.Struct("<BBBQ")  # sysid u8, flags u8, lost count u8, hold_t_us u64
_REPORT_LANDED, _REPORT_DETECTED, _REPORT_HOLD = 1, 2, 4


@dataclass(frozen=True)
class AgentReport:
    """How one vehicle's agent ended, as it tells a supervisor that did not start it.

    Either an outcome (``status`` and the fields of ``gcs.agents.agent.AgentOutcome``) or, with
    ``status`` empty, the ``error`` that ended it without one (a preflight failure).

    Attributes:
        sysid: the vehicle.
        status: the outcome's status (at most 255 bytes of UTF-8), empty for an error.
        reason: the outcome's sentence (at most 65535 bytes).
        lost: system ids the agent found silent (at most 255).
        landed: the vehicle was seen disarmed at the end.
        hold_t_us: the step the vehicle began to hold at, or None.
        detected: this vehicle's own detection caused the hold.
        error: why the agent ended without an outcome (at most 65535 bytes).
        tlog: where the agent wrote the vehicle's tlog, a path on the agent's host (empty: none).
    """

    sysid: int
    status: str = ""
    reason: str = ""
    lost: tuple[int, ...] = ()
    landed: bool = False
    hold_t_us: int | None = None
    detected: bool = False
    error: str = ""
    tlog: str = ""

    def __post_init__(self) -> None:
        _sysid("sysid", self.sysid)
        _text("status", self.status, MAX_U8)
        for name in ("reason", "error", "tlog"):
            _text(name, getattr(self, name), MAX_U16)
        lost = tuple(_sysid(f"lost[{n}]", s) for n, s in enumerate(self.lost))
        _uint("number of lost vehicles", len(lost), MAX_U8)
        object.__setattr__(self, "lost", lost)
        if self.hold_t_us is not None:
            _uint("hold_t_us", self.hold_t_us, MAX_U64)
        if not self.status and not self.error:
            raise CodecError("a report holds an outcome (status) or an error; this one has neither")


def encode_report(report: AgentReport) -> bytes:
    """The payload of an agent's report."""
    flags = (
        (_REPORT_LANDED if report.landed else 0)
        | (_REPORT_DETECTED if report.detected else 0)
        | (_REPORT_HOLD if report.hold_t_us is not None else 0)
    )
    parts = [
        _HEADER.pack(VERSION, MessageType.REPORT),
        _REPORT_FIXED.pack(report.sysid, flags, len(report.lost), report.hold_t_us or 0),
        bytes(report.lost),
    ]
    for layout, name in ((_U8, "status"), (_U16, "reason"), (_U16, "error"), (_U16, "tlog")):
        data = getattr(report, name).encode("utf-8")
        parts += [layout.pack(len(data)), data]
    return b"".join(parts)


def decode_report(payload: bytes) -> AgentReport:
    """Decode an agent's report (raises :class:`CodecError` on anything malformed)."""
    payload = bytes(payload)
    _check_header(payload, MessageType.REPORT)
    reader = _Reader(payload, _HEADER.size, "report")
    sysid, flags, count, hold_t_us = reader.take(_REPORT_FIXED, "the fixed fields")
    if flags & ~(_REPORT_LANDED | _REPORT_DETECTED | _REPORT_HOLD):
        raise CodecError(f"report flags {flags:#04x} hold unknown bits")
    lost = tuple(reader.take(_U8, "the lost vehicles")[0] for _ in range(count))
    status = reader.text(_U8, "the status")
    reason = reader.text(_U16, "the reason")
    error = reader.text(_U16, "the error")
    tlog = reader.text(_U16, "the tlog path")
    reader.finish()
    return AgentReport(
        sysid,
        status,
        reason,
        lost,
        bool(flags & _REPORT_LANDED),
        hold_t_us if flags & _REPORT_HOLD else None,
        bool(flags & _REPORT_DETECTED),
        error,
        tlog,
    )


def encode_land_request(reason: str) -> bytes:
    """The payload of the supervisor's request that every agent land now, with why (for the logs)."""
    return _HEADER.pack(VERSION, MessageType.LAND) + _text("reason", reason, MAX_U16)


def decode_land_request(payload: bytes) -> str:
    """The reason of a land request (raises :class:`CodecError` on anything malformed)."""
    payload = bytes(payload)
    _check_header(payload, MessageType.LAND)
    try:
        return payload[_HEADER.size :].decode("utf-8")
    except UnicodeDecodeError:
        raise CodecError("the land request's reason is not valid UTF-8") from None
