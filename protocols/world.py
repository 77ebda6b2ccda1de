"""The world a swarm flies in: obstacles, wind, the home point and where the vehicles start.

These frozen pydantic models are shared by the SITL (collisions, wind), the mission schema (which
embeds them), the planner and the metrics. Everything is in the ENU mission frame, SI units:
positions in metres (x east, y north, z up), speeds in m/s, times in seconds. Angles in files are
degrees (``initial_yaw_deg``, the paper's ψ: 0 faces east, counter-clockwise positive).

Obstacles are vertical prisms standing on the ground (z = 0): a footprint in the horizontal plane
and an optional height (``None`` means taller than anything flies).

Every number is finite and within a range a swarm can fly in, so that a file cannot hand the
simulator or the planner a value that overflows later (1e308 m positions and 1e308 m/s winds
were accepted and ended runs in ``OverflowError``): coordinates and lengths within
:data:`MAX_EXTENT_M`, wind speeds within :data:`MAX_WIND_MPS`, times within :data:`MAX_TIME_S`;
and lists are bounded (:data:`MAX_OBSTACLES`, :data:`MAX_POLYGON_VERTICES`, :data:`MAX_GUSTS`),
which bounds the polygon checks (quadratic in the vertices) and the planner's work.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from protocols.errors import UserError
from protocols.mission_file import read_bounded_document

MAX_EXTENT_M = 10_000.0
"""The largest coordinate or length, metres: 10 km, beyond any radio link of a swarm."""
MAX_WIND_MPS = 100.0
"""The largest wind, gust or turbulence speed, m/s (a hurricane is 33 m/s; a quadrotor flies in 15)."""
MAX_TIME_S = 86_400.0
"""The latest time in a file, seconds of simulated time (a day)."""
MAX_OBSTACLES = 200
MAX_POLYGON_VERTICES = 64
MAX_GUSTS = 100
MAX_START_POSES = 254
"""Start poses of a world: one per vehicle, and the SITL serves at most 254 (system ids 1..254)."""

Coordinate = Annotated[float, Field(ge=-MAX_EXTENT_M, le=MAX_EXTENT_M)]
Length = Annotated[float, Field(gt=0.0, le=MAX_EXTENT_M)]
WindSpeed = Annotated[float, Field(ge=-MAX_WIND_MPS, le=MAX_WIND_MPS)]
Time = Annotated[float, Field(ge=0.0, le=MAX_TIME_S)]
Heading = Annotated[float, Field(ge=-360.0, le=360.0)]
"""An angle in degrees, one turn either way."""
Vec2 = tuple[Coordinate, Coordinate]
Vec3 = tuple[Coordinate, Coordinate, Coordinate]
WindVec3 = tuple[WindSpeed, WindSpeed, WindSpeed]


class _Frozen(BaseModel):
    """Base of every world model: immutable, unknown fields rejected, no NaN or infinity."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Circle(_Frozen):
    """A round obstacle (a pole, a tree, a silo).

    Attributes:
        center_m: centre ``(x, y)`` in metres, ENU.
        radius_m: radius in metres, > 0.
        height_m: top of the obstacle above the ground in metres; ``None`` is unbounded.
    """

    kind: Literal["circle"] = "circle"
    center_m: Vec2
    radius_m: Length
    height_m: Length | None = None


class Segment(_Frozen):
    """A wall: the segment from ``start_m`` to ``end_m`` thickened by ``thickness_m`` (total width).

    Attributes:
        start_m: one end ``(x, y)`` in metres, ENU.
        end_m: the other end ``(x, y)`` in metres, ENU.
        thickness_m: full wall thickness in metres (the wall extends half of it on each side and
            round the ends); 0 is an infinitely thin wall.
        height_m: top of the wall above the ground in metres; ``None`` is unbounded.
    """

    kind: Literal["segment"] = "segment"
    start_m: Vec2
    end_m: Vec2
    thickness_m: float = Field(default=0.0, ge=0.0, le=MAX_EXTENT_M)
    height_m: Length | None = None

    @model_validator(mode="after")
    def _has_length(self) -> Segment:
        if self.start_m == self.end_m and self.thickness_m == 0.0:
            raise ValueError("a segment of zero length and zero thickness is no obstacle")
        return self


class Polygon(_Frozen):
    """A building footprint: a simple (non-self-intersecting) polygon, vertices in either order.

    Attributes:
        vertices_m: at least three ``(x, y)`` vertices in metres, ENU; the last joins the first.
        height_m: top of the obstacle above the ground in metres; ``None`` is unbounded.
    """

    kind: Literal["polygon"] = "polygon"
    vertices_m: list[Vec2] = Field(min_length=3, max_length=MAX_POLYGON_VERTICES)
    height_m: Length | None = None

    @field_validator("vertices_m")
    @classmethod
    def _simple(cls, vertices: list[Vec2]) -> list[Vec2]:
        count = len(vertices)
        area2 = sum(
            vertices[i][0] * vertices[(i + 1) % count][1] - vertices[(i + 1) % count][0] * vertices[i][1]
            for i in range(count)
        )
        if abs(area2) < 1e-12:
            raise ValueError("the polygon has zero area")
        edges = [(vertices[i], vertices[(i + 1) % count]) for i in range(count)]
        for i in range(count):
            for j in range(i + 1, count):
                if j == i + 1 or (i == 0 and j == count - 1):
                    continue  # neighbouring edges share a vertex
                if _segments_cross(*edges[i], *edges[j]):
                    raise ValueError(f"the polygon is not simple: edge {i} crosses edge {j}")
        return vertices


def _segments_cross(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool:
    """True when closed segments ab and cd share a point (used only to validate polygons)."""

    def orient(p: Vec2, q: Vec2, r: Vec2) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    def on_segment(p: Vec2, q: Vec2, r: Vec2) -> bool:
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return True
    return (
        (o1 == 0 and on_segment(a, b, c))
        or (o2 == 0 and on_segment(a, b, d))
        or (o3 == 0 and on_segment(c, d, a))
        or (o4 == 0 and on_segment(c, d, b))
    )


Obstacle = Annotated[Circle | Segment | Polygon, Field(discriminator="kind")]


class Gust(_Frozen):
    """A discrete gust added to the wind between ``start_s`` and ``end_s`` (simulated time).

    Attributes:
        start_s: when the gust begins, seconds since the simulation started.
        end_s: when it ends (> start_s).
        peak_mps: the gust's peak ENU velocity ``(x, y, z)`` in m/s.
        shape: ``half_sine`` rises and falls as sin(π τ), ``one_minus_cosine`` as (1 − cos 2π τ)/2
            (the MIL-F-8785C discrete gust, smooth at both ends), ``step`` is the peak throughout;
            τ ∈ [0, 1] is the fraction of the gust's duration elapsed.
    """

    start_s: Time
    end_s: Time
    peak_mps: WindVec3
    shape: Literal["half_sine", "one_minus_cosine", "step"] = "half_sine"

    @model_validator(mode="after")
    def _ordered(self) -> Gust:
        if not self.end_s > self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be after start_s ({self.start_s})")
        return self


class Turbulence(_Frozen):
    """Continuous Dryden turbulence (MIL-F-8785C spectra) on top of the constant wind and gusts.

    Axis x uses the longitudinal spectrum, y and z the transverse one. The field is "frozen" and
    carried past the vehicle at ``reference_speed_mps`` (Taylor's hypothesis), which turns the
    length scales into time scales ``L / V``.

    Attributes:
        model: only ``dryden``.
        intensity_mps: standard deviation σ of each ENU component in m/s (>= 0).
        length_scale_m: length scale L of each component in metres (> 0).
        reference_speed_mps: the speed V that carries the frozen field, m/s (> 0).
        per_vehicle: each vehicle sees its own independent realisation (seeded per vehicle); when
            false all share one field, delayed by their position along the carrying direction.
    """

    model: Literal["dryden"] = "dryden"
    intensity_mps: WindVec3
    length_scale_m: tuple[Length, Length, Length] = (200.0, 200.0, 50.0)
    reference_speed_mps: float = Field(default=5.0, gt=0.0, le=MAX_WIND_MPS)
    per_vehicle: bool = True

    @field_validator("intensity_mps")
    @classmethod
    def _non_negative(cls, value: Vec3) -> Vec3:
        if min(value) < 0.0:
            raise ValueError("every intensity must be >= 0 m/s")
        return value

    @field_validator("length_scale_m")
    @classmethod
    def _positive(cls, value: Vec3) -> Vec3:
        if min(value) <= 0.0:
            raise ValueError("every length scale must be > 0 m")
        return value


class Wind(_Frozen):
    """The air's ENU velocity: constant part, plus gusts, plus optional turbulence.

    Attributes:
        constant_mps: steady wind ``(x, y, z)`` in m/s (the velocity of the air, not its origin).
        gusts: discrete gusts, summed where they overlap.
        turbulence: continuous turbulence, or ``None``.
    """

    constant_mps: WindVec3 = (0.0, 0.0, 0.0)
    gusts: list[Gust] = Field(default_factory=list, max_length=MAX_GUSTS)
    turbulence: Turbulence | None = None


class Home(_Frozen):
    """The WGS84 point the local ENU origin sits on (what GLOBAL_POSITION_INT is relative to).

    The default is a plausible flying field (Toulouse-Francazal, France), so that tools that draw a
    map show something sensible. The altitude, metres above mean sea level, is within −1 km (the
    Dead Sea is at −430 m) and 10 km.
    """

    lat_deg: float = Field(default=43.5453, ge=-90.0, le=90.0)
    lon_deg: float = Field(default=1.3675, ge=-180.0, le=180.0)
    alt_m: float = Field(default=160.0, ge=-1000.0, le=10_000.0)


class World(_Frozen):
    """Obstacles, wind, home and the vehicles' start poses.

    Attributes:
        obstacles: vertical prisms on the ground (a mission's mapped and unmapped ones together,
            at most :data:`MAX_OBSTACLES` of each).
        wind: the wind field.
        home: the WGS84 origin of the local frame.
        initial_positions_m: ENU start position ``(x, y, z)`` of each vehicle in metres, in vehicle
            index order; ``None`` lets the simulator place them.
        initial_yaw_deg: start heading ψ of each vehicle in degrees (paper frame: 0 faces east);
            ``None`` is 0 for all.
    """

    obstacles: list[Obstacle] = Field(default_factory=list, max_length=2 * MAX_OBSTACLES)
    wind: Wind = Field(default_factory=Wind)
    home: Home = Field(default_factory=Home)
    initial_positions_m: Annotated[list[Vec3], Field(max_length=MAX_START_POSES)] | None = None
    initial_yaw_deg: Annotated[list[Heading], Field(max_length=MAX_START_POSES)] | None = None

    @field_validator("initial_positions_m")
    @classmethod
    def _on_or_above_ground(cls, positions: list[Vec3] | None) -> list[Vec3] | None:
        for index, position in enumerate(positions or []):
            if position[2] < 0.0:
                raise ValueError(f"vehicle {index} starts below the ground (z = {position[2]} m); use z >= 0")
        return positions

    @model_validator(mode="after")
    def _same_count(self) -> World:
        if (
            self.initial_positions_m is not None
            and self.initial_yaw_deg is not None
            and len(self.initial_positions_m) != len(self.initial_yaw_deg)
        ):
            raise ValueError(
                f"initial_yaw_deg has {len(self.initial_yaw_deg)} entries but initial_positions_m has "
                f"{len(self.initial_positions_m)}; give one per vehicle"
            )
        return self


def describe_validation_error(error: ValidationError, source: str) -> str:
    """One sentence naming the source and each failing field path (``obstacles.1.radius_m``).

    The mission schema uses this too, so that every file error reads the same way.
    """
    problems = []
    for item in error.errors():
        location = ".".join(str(part) for part in item["loc"]) or "(top level)"
        problems.append(f"{location}: {item['msg']}")
    return f"{source}: invalid " + "; ".join(problems)


def read_document(path: str | Path) -> object:
    """Parse a YAML or JSON file into plain data, as a UserError if unreadable.

    Read within the limits of :mod:`protocols.mission_file` (size, nesting, alias expansion; a
    regular file only), which a world file given to ``swarm-gcs sitl`` needs as much as a mission.
    """
    data, _node = read_bounded_document(path, "world file")
    return data


def load_world(path: str | Path) -> World:
    """Load a world file (YAML or JSON).

    Raises:
        UserError: the file cannot be read or parsed, or a field is invalid; the message names the
            file and the field path.
    """
    data = read_document(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise UserError(
            f"{path}: the top level must be a mapping of world fields, got {type(data).__name__}."
        )
    try:
        return World.model_validate(data)
    except ValidationError as error:
        raise UserError(describe_validation_error(error, str(path))) from error
