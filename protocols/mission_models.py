"""The sections of a mission file, as frozen pydantic models (the top level is protocols/mission.py).

Every model forbids unknown keys, so a typo is an error rather than a silently ignored setting,
and rejects NaN and infinity. Positions are ENU metres in the mission frame (x east, y north,
z up); angles are degrees in the file and radians inside the code; times carry their unit in
the name (``_s``, ``_us``). Vehicles are referred to by name or by system id wherever a section
names one (``VehicleRef``).

Every number has a documented range a swarm can fly with (below, on each field; coordinates,
lengths, winds and times as in protocols/world.py), and every list and text a length limit: a
file once set speeds, offsets and timeouts to 1e308 and a 1 µs physics step, and ``run`` then
ended in ``OverflowError`` or ran for ever. The ranges are wide (ten times what the shipped
missions use, or more); a value outside one is a mistake, not a tuning.
"""

from __future__ import annotations

from typing import Annotated, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from protocols.formations import FormationKind
from protocols.mavlink_profile import DEFAULT_MESSAGE_RATES_HZ, MAX_VEHICLES
from protocols.world import MAX_TIME_S, Heading, Length, Time, Vec3

VehicleRef = int | str


Speed = Annotated[float, Field(gt=0.0, le=30.0)]
"""A speed the GCS commands, m/s, in (0, 30] (a racing quadrotor's top speed)."""
Gain = Annotated[float, Field(gt=0.0, le=100.0)]
"""A controller gain, in (0, 100] of its unit (the defaults are 0.5 to 5)."""
Timeout = Annotated[float, Field(gt=0.0, le=3600.0)]
"""A wait, s, in (0, 3600]."""
Mass = Annotated[float, Field(gt=0.0, le=1000.0)]
"""A vehicle's mass, kg, in (0, 1000]."""
Thrust = Annotated[float, Field(gt=0.0, le=100_000.0)]
"""A vehicle's maximum collective thrust, N, in (0, 100 000]."""
Rate = Annotated[float, Field(gt=0.0, le=1000.0)]
"""A message rate, Hz, in (0, 1000]."""
MAX_FORMATIONS = 64
MAX_WAYPOINTS = 1000
MAX_ENDPOINTS = 16
MAX_TEXT = 256
MAX_EDGES = MAX_VEHICLES * (MAX_VEHICLES - 1) // 2
"""Every pair of 254 vehicles once."""
Endpoint = Annotated[str, Field(pattern=r"^[a-z0-9]+/.+$", max_length=MAX_TEXT)]
"""A zenoh endpoint, ``<protocol>/<address>``."""

NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_-]*$"
# pymavlink connection strings the GCS accepts for an attached vehicle (see mavutil.mavlink_connection).
CONNECTION_PREFIXES = ("tcp:", "tcpin:", "udp:", "udpin:", "udpout:", "udpbcast:", "/dev/", "COM")
SITL = "sitl"
# What flies a vehicle: ``auto`` reads it from HEARTBEAT (and AUTOPILOT_VERSION, which tells the
# built-in SITL from ArduPilot); the others force a profile (gcs/vehicle/profiles.py).
AutopilotKind = Literal["auto", "ardupilot", "px4", "builtin_sitl"]


class Section(BaseModel):
    """Base of every mission model: frozen, unknown keys rejected, numbers finite."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class VehicleModel(Section):
    """Mass and thrust of a vehicle type, which the GCS needs to turn accelerations into thrust.

    Left out (None), the GCS reads them from the vehicle's parameters (``VEH_MASS_KG``,
    ``VEH_THR_MAX_N``), which only the built-in SITL has: an attached autopilot needs both here.
    """

    mass_kg: Mass | None = None
    max_thrust_n: Thrust | None = None


class Signing(Section):
    """MAVLink 2 signing of a vehicle link (protocols/mavlink_signing.py; docs/AUTOPILOTS.md).

    Attributes:
        key_file: the file holding the 32-byte secret key (32 raw bytes, 64 hex digits, or a
            one-line passphrase hashed with SHA-256 as MAVProxy does), private to its owner; a
            relative path is taken from the directory the GCS runs in. The key itself never
            appears in the mission.
        accept_unsigned: the GCS also accepts unsigned frames from the vehicle (and the built-in
            SITL from the GCS); badly signed and replayed frames are refused all the same. Off:
            signed-only, every unsigned frame refused and counted.
        link_id: the link id of the GCS's signed frames on this link, 0..255; None: the
            vehicle's system id, one distinct id per vehicle link.
    """

    key_file: Annotated[str, Field(min_length=1, max_length=4096)]
    accept_unsigned: bool = False
    link_id: Annotated[int, Field(ge=0, le=255)] | None = None


class Vehicle(Section):
    """One vehicle of the swarm.

    Attributes:
        system_id: MAVLink system id, 1..254 (255 is the GCS). Built-in SITL vehicles must be
            numbered 1..N, since the simulator gives vehicle index i the id i + 1.
        name: a short identifier (letter first; letters, digits, ``_`` and ``-``).
        role: initial role. The first leader in the file is the swarm leader: it tracks the
            reference, and the formation's offsets are from it (its own is zero). Every other leader
            is a co-leader, pinned to its own slot (the reference plus its offset) as the swarm leader
            is to the reference, weighted by its neighbours; followers fly the consensus of Eq. 8.
        connection: ``sitl`` for the built-in simulator, or a pymavlink connection string
            (``tcp:host:port``, ``udpin:0.0.0.0:14550``, ``/dev/ttyUSB0,57600``, ...).
        initial_position_m: ENU start position; for SITL vehicles where the simulator puts them.
        initial_yaw_deg: start heading in the paper's convention (0 faces east, counter-clockwise).
        model: overrides the mission's ``vehicle_model`` for this vehicle.
        autopilot: overrides ``autopilot.kind`` for this vehicle.
        signing: MAVLink 2 signing of this vehicle's link, overriding ``autopilot.signing``.
    """

    system_id: Annotated[int, Field(ge=1, le=254)]
    name: Annotated[str, Field(pattern=NAME_PATTERN, max_length=32)]
    role: Literal["leader", "follower"] = "follower"
    connection: Annotated[str, Field(max_length=MAX_TEXT)] = SITL
    initial_position_m: Vec3
    initial_yaw_deg: Heading = 0.0
    model: VehicleModel | None = None
    autopilot: AutopilotKind | None = None
    signing: Signing | None = None

    @field_validator("connection")
    @classmethod
    def _known_connection(cls, value: str) -> str:
        if value != SITL and not value.startswith(CONNECTION_PREFIXES):
            raise ValueError(
                f"expected 'sitl' or a pymavlink connection string starting with one of "
                f"{', '.join(CONNECTION_PREFIXES)}, got {value!r}"
            )
        return value


class GeneratedFormation(Section):
    """A formation from a generator of protocols/formations.py.

    Attributes:
        kind: diamond, line (single file), abreast, v or grid.
        spacing_m: step between neighbouring slots.
        heading_deg: where the formation's "forward" points in the formation frame (0 = +x,
            90 = +y); e.g. 90 for a swarm flying north with ``rotate_with_heading`` off.
        columns: vehicles per row (grid only; default ⌈√n⌉).
        slots: the vehicles in slot order, all of them once; the first takes the zero offset.
            Default: the leaders, then the followers, each in file order.
    """

    kind: FormationKind
    spacing_m: Length
    heading_deg: Heading = 0.0
    columns: Annotated[int, Field(ge=1, le=MAX_VEHICLES)] | None = None
    slots: Annotated[list[VehicleRef], Field(max_length=MAX_VEHICLES)] | None = None


class CustomFormation(Section):
    """Offsets given one by one, keyed by vehicle name or system id, in the formation frame (m)."""

    kind: Literal["custom"]
    offsets_m: Annotated[dict[VehicleRef, Vec3], Field(max_length=MAX_VEHICLES)]


Formation = Annotated[GeneratedFormation | CustomFormation, Field(discriminator="kind")]


class EdgesTopology(Section):
    """Explicit undirected neighbour pairs."""

    kind: Literal["edges"]
    edges: Annotated[list[tuple[VehicleRef, VehicleRef]], Field(min_length=1, max_length=MAX_EDGES)]


class CompleteTopology(Section):
    """Every vehicle neighbours every other."""

    kind: Literal["complete"]


class RingTopology(Section):
    """Each vehicle neighbours the next in file order, and the last the first."""

    kind: Literal["ring"]


class NearestTopology(Section):
    """Each vehicle neighbours its k nearest in the default formation's offsets (union, undirected).

    ``k`` is at most 253 (a vehicle has at most 253 others); that it is below the swarm's size
    is a cross-field check.
    """

    kind: Literal["nearest_k"]
    k: Annotated[int, Field(ge=1, le=MAX_VEHICLES - 1)] = 2


Topology = Annotated[
    EdgesTopology | CompleteTopology | RingTopology | NearestTopology, Field(discriminator="kind")
]


class Reference(Section):
    """The leaders' reference path: climb first, then a goal or waypoints at cruise speed.

    Attributes:
        goal_m: the one point to fly to (ENU), or
        waypoints_m: the points to fly through in order (at most 1000), the last being the goal.
        cruise_speed_mps: speed along the path, in (0, 30] m/s.
        climb_speed_mps: vertical speed of the first climb, in (0, 30] m/s.
        climb_altitude_m: altitude (z) reached by a vertical climb before the path starts; None
            flies the path from the start position directly.
        acceptance_radius_m: distance at which a waypoint, or the goal, counts as reached.
    """

    goal_m: Vec3 | None = None
    waypoints_m: Annotated[list[Vec3], Field(min_length=1, max_length=MAX_WAYPOINTS)] | None = None
    cruise_speed_mps: Speed = 1.0
    climb_speed_mps: Speed = 1.0
    climb_altitude_m: Length | None = None
    acceptance_radius_m: Length = 0.2

    @model_validator(mode="after")
    def _goal_or_waypoints(self) -> Self:
        if (self.goal_m is None) == (self.waypoints_m is None):
            raise ValueError("give exactly one of goal_m or waypoints_m")
        return self

    def points_m(self) -> list[Vec3]:
        """The path's points in order, ending with the goal."""
        return list(self.waypoints_m) if self.waypoints_m is not None else [self.goal_m]


class PositionGains(Section):
    """Position backstepping gains of paper Eq. 24 (1/s); the attitude gains k1..k6 live on the SITL.

    Each pair shapes one axis's error dynamics ``ė_odd = −k_odd e_odd + e_even``,
    ``ė_even = −e_odd − k_even e_even``: larger is faster and stiffer.
    """

    k7: Gain = 2.0  # x position error
    k8: Gain = 4.5  # x velocity error
    k9: Gain = 2.0  # y position error
    k10: Gain = 4.5  # y velocity error
    k11: Gain = 2.5  # z position error
    k12: Gain = 5.0  # z velocity error


class FormationGains(Section):
    """Sliding-mode formation gains (DESIGN.md, Eq. 25–30 as corrected).

    The surface is ``s = ė + λ e`` on the consensus error and the command
    ``a = ẍ̄ᵈ + λ ė + η sat(s/Φ) + k s``.
    """

    lambda_per_s: Gain = 2.5  # λ, slope of the sliding surface
    eta_mps2: Gain = 0.5  # η, reaching gain
    k_per_s: Gain = 3.0  # k, proportional reaching gain
    phi_mps: Gain = 0.5  # Φ, boundary layer width against chattering


class Gains(Section):
    """Controller gains carried by the mission; defaults tuned on the SITL (S1 settles in about 2 s)."""

    position: PositionGains = PositionGains()
    formation: FormationGains = FormationGains()
    # Time constant (s) of every vehicle's wind estimate, subtracted from both laws' commands (the
    # integral action against steady wind, gcs/core/disturbance.py); 0 turns the estimate off.
    disturbance_tau_s: Annotated[float, Field(ge=0.0, le=10.0)] = 0.3


class Geofence(Section):
    """An ENU box every start, waypoint and goal must be inside; the GCS holds the swarm in it."""

    min_m: Vec3
    max_m: Vec3

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if not all(low < high for low, high in zip(self.min_m, self.max_m, strict=True)):
            raise ValueError(f"min_m {self.min_m} must be below max_m {self.max_m} on every axis")
        return self

    def contains(self, point_m: Vec3) -> bool:
        """True when the point is inside the box (boundary included)."""
        return all(lo <= p <= hi for lo, p, hi in zip(self.min_m, point_m, self.max_m, strict=True))


class Safety(Section):
    """Limits the GCS keeps and the checks a mission must pass before anything flies.

    Attributes:
        min_separation_m: least distance between any two vehicles, starts included.
        obstacle_margin_m: inflation of every obstacle for the planner and for the checks.
        max_tilt_deg: largest tilt of the thrust axis commanded.
        max_thrust_fraction: largest collective thrust commanded, as a fraction of the maximum.
        geofence: optional box the swarm must stay in.
        link_loss_timeout_s: silence after which a vehicle's MAVLink link counts as lost.
        neighbour_max_age_s: oldest neighbour state a real-time agent still uses.
        max_touchdown_speed_mps: an autopilot's report of hitting the ground faster than this
            (ArduPilot SITL's "SIM Hit ground at X m/s") counts as a collision.
        max_formation_error_m: once a formation has formed, no follower may stray farther than this
            from its slot (the run's verdict, judged from the logs); the default is half the default
            minimum separation.
        hold_s: how long the swarm holds in the air, once an unmapped obstacle blocks its flight,
            before it lands where it is (time for an operator to see the report).
        vehicle_loss_s: a vehicle whose agent has published no state for this long is lost
            (simulated time in lockstep, the swarm clock in real time), and so is one whose own
            telemetry stopped for this long; ``docs/RESILIENCE.md``.
        on_vehicle_loss: ``continue``: the rest of the swarm elects a new leader if need be,
            repairs its neighbour graph and flies on; ``land``: every vehicle lands where it is.
            Either way a run that lost a vehicle fails (exit status 1), naming it.
        partition_hold_s: how long the vehicles left without a majority by a burst of losses (the
            view from the small side of a network partition) hold in the air for the rest to be
            heard again, and rejoin them, before they land where they are; 0 lands them at once.

    Ranges: separation and margin up to 100 m, timeouts and ages up to 60 s, the holds up to an
    hour, the touchdown speed up to 30 m/s, the formation error up to 100 m.
    """

    min_separation_m: Annotated[float, Field(gt=0.0, le=100.0)] = 1.0
    obstacle_margin_m: Annotated[float, Field(ge=0.0, le=100.0)] = 1.0
    max_tilt_deg: Annotated[float, Field(gt=0.0, lt=90.0)] = 30.0
    max_thrust_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.9
    geofence: Geofence | None = None
    link_loss_timeout_s: Annotated[float, Field(gt=0.0, le=60.0)] = 2.0
    neighbour_max_age_s: Annotated[float, Field(gt=0.0, le=60.0)] = 0.5
    hold_s: Timeout = 5.0
    max_touchdown_speed_mps: Speed = 1.5
    max_formation_error_m: Annotated[float, Field(gt=0.0, le=100.0)] = 0.5
    vehicle_loss_s: Annotated[float, Field(ge=0.05, le=60.0)] = 0.4
    on_vehicle_loss: Literal["continue", "land"] = "continue"
    partition_hold_s: Annotated[float, Field(ge=0.0, le=3600.0)] = 10.0


class Timing(Section):
    """Simulated time and rates.

    Attributes:
        physics_step_us: SITL integration step.
        control_period_us: GCS control period; a whole number of physics steps.
        telemetry_rates_hz: stream rates by MAVLink message name, merged over the defaults of
            protocols/mavlink_profile.py; each period must be a whole number of control periods.
        clock: ``lockstep`` (deterministic, as fast as the CPU allows) or ``realtime``.
        speed_up: simulated seconds per wall second in ``realtime``.
        seed: seed of every random stream (turbulence, sensor noise), per vehicle by spawning.
        time_limit_s: simulated time after which the mission is failed.

    Ranges: the physics step from 100 µs to 20 ms (a 1 µs step was accepted and made a run 2,000
    times slower), the control period from 1 ms to 1 s, rates up to 1 kHz (at most 64 names),
    the speed-up up to 1000, the seed an unsigned 64-bit number, the time limit up to a day.
    """

    physics_step_us: Annotated[int, Field(ge=100, le=20_000)] = 2000
    control_period_us: Annotated[int, Field(ge=1000, le=1_000_000)] = 20000
    telemetry_rates_hz: Annotated[
        dict[Annotated[str, Field(pattern=r"^[A-Z][A-Z0-9_]*$", max_length=64)], Rate],
        Field(max_length=64),
    ] = Field(default_factory=lambda: dict(DEFAULT_MESSAGE_RATES_HZ))
    clock: Literal["lockstep", "realtime"] = "lockstep"
    speed_up: Annotated[float, Field(gt=0.0, le=1000.0)] = 1.0
    seed: Annotated[int, Field(ge=0, le=2**64 - 1)] = 0
    time_limit_s: Annotated[float, Field(gt=0.0, le=MAX_TIME_S)] = 120.0

    @field_validator("telemetry_rates_hz", mode="before")
    @classmethod
    def _over_defaults(cls, value: object) -> object:
        return {**DEFAULT_MESSAGE_RATES_HZ, **value} if isinstance(value, dict) else value


class SilenceFault(Section):
    """A simulated vehicle that goes silent in flight, as with a dead radio (fault injection).

    Attributes:
        vehicle: the vehicle (name or system id); it must be simulated (``connection: sitl``).
        silent_at_s: simulated time from which it sends nothing and ignores what it receives;
            its physics (and its autopilot's setpoint-loss failsafe) keep running.
    """

    vehicle: VehicleRef
    silent_at_s: Time


class Outputs(Section):
    """Where a run writes its tlogs, metrics.json and figures."""

    directory: Annotated[str, Field(min_length=1, max_length=4096)] = "runs"
    plots: bool = True


class Planner(Section):
    """Algorithm 1 settings.

    Attributes:
        detection_range_m: distance at which the leader "sees" an obstacle (as in the paper).
        look_ahead_m: path length checked ahead for clearance before switching back.
        cost: what the planner minimises among feasible candidates.
    """

    detection_range_m: Annotated[float, Field(gt=0.0, le=1000.0)] = 15.0
    look_ahead_m: Annotated[float, Field(gt=0.0, le=1000.0)] = 10.0
    cost: Literal["path_length", "energy"] = "path_length"


class Zenoh(Section):
    """The neighbour channel's session (see ChannelConfig in gcs/agents/neighbours.py).

    Attributes:
        mode: ``peer`` (no router needed on one machine) or ``client`` (through a router).
        listen: endpoints to listen on, e.g. ``tcp/0.0.0.0:7447``.
        connect: endpoints of peers or a router to connect to.
        multicast_scouting: find peers on the LAN by multicast (off keeps a run private).
        presence_timeout_s: time after which a silent neighbour is reported gone.
        secrets: a YAML/JSON file (relative to the mission file) naming the TLS certificates and
            keys and/or the user and password that make only the swarm's members able to read
            and publish its keys (docs/SECURITY.md). None: no security, and every session
            listens on loopback only. Keys and passwords never go in the mission itself.
    """

    mode: Literal["peer", "client"] = "peer"
    listen: list[Endpoint] = Field(default_factory=list, max_length=MAX_ENDPOINTS)
    connect: list[Endpoint] = Field(default_factory=list, max_length=MAX_ENDPOINTS)
    multicast_scouting: bool = False
    presence_timeout_s: Annotated[float, Field(gt=0.0, le=60.0)] = 2.0
    secrets: Annotated[str, Field(min_length=1, max_length=MAX_TEXT)] | None = None

    @model_validator(mode="after")
    def _client_connects(self) -> Self:
        if self.mode == "client" and not self.connect:
            raise ValueError("mode 'client' needs at least one endpoint in connect (the router)")
        return self


class GeodeticPoint(Section):
    """A WGS84 point: latitude and longitude in degrees, altitude in metres above mean sea level."""

    lat_deg: Annotated[float, Field(ge=-90.0, le=90.0)]
    lon_deg: Annotated[float, Field(ge=-180.0, le=180.0)]
    alt_m: Annotated[float, Field(ge=-1000.0, le=10000.0)]


class FrameSettings(Section):
    """Where the mission frame sits on the Earth, and how far a vehicle may stand from its start.

    Attributes:
        origin: the WGS84 point of the mission frame's (0, 0, 0) (x east, y north, z up). None:
            the first leader's home (where it stands at preflight) minus its
            ``initial_position_m``, so the leader stands exactly on its start.
        start_tolerance_m: preflight refuses a vehicle standing farther than this from its
            ``initial_position_m`` (horizontal and vertical together), naming the distances: the
            plan and the formation's first slots are computed from the starts the file gives.
    """

    origin: GeodeticPoint | None = None
    start_tolerance_m: Annotated[float, Field(gt=0.0, le=1000.0)] = 1.0


class AutopilotSettings(Section):
    """How the GCS treats the vehicles' autopilots (gcs/vehicle/profiles.py).

    Attributes:
        kind: the profile of every vehicle without its own ``autopilot``; ``auto`` detects it.
        configure: the GCS may set the autopilot parameters its profile needs (ArduPilot:
            ``GUID_OPTIONS`` bit 3 so that thrust is thrust, and the GCS failsafe); without it
            a vehicle whose parameters differ is refused in preflight, naming them.
        gcs_failsafe: what a vehicle does when the GCS stops talking to it, where the profile
            can set it (ArduPilot ``FS_GCS_ENABLE``; PX4 ``COM_OF_LOSS_T``/``COM_OBL_RC_ACT``):
            ``land`` or ``rtl``; ``keep`` leaves the autopilot's own setting.
        readiness_timeout_s: how long preflight waits for a position estimate, the EKF origin
            and the pre-arm checks (a freshly booted ArduPilot needs about 45 s).
        signing: MAVLink 2 signing of every vehicle link without its own ``signing`` (one key
            for the swarm); None: unsigned.
    """

    kind: AutopilotKind = "auto"
    configure: bool = False
    gcs_failsafe: Literal["land", "rtl", "keep"] = "land"
    readiness_timeout_s: Timeout = 120.0
    signing: Signing | None = None
