"""The MAVLink profile both sides agree on: ids, ports, flight modes, parameter names and rates.

Flight modes are ArduPilot Copter's custom modes (HEARTBEAT autopilot ARDUPILOTMEGA, type
QUADROTOR), so that pymavlink's ``mode_mapping()``, MAVProxy and QGroundControl name them
correctly. The SITL implements only the modes listed in :class:`CopterMode`; any other custom mode
is refused with MAV_RESULT_DENIED.

Differences from ArduPilot worth knowing when attaching a real vehicle: our GUIDED mode treats
SET_ATTITUDE_TARGET thrust as normalised collective thrust (ArduPilot does so only with
GUID_OPTIONS bit 3 set; by default it reads it as a climb rate).
"""

from __future__ import annotations

from enum import IntEnum

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER, what ground stations use
AUTOPILOT_COMPONENT_ID = 1

TCP_BASE_PORT = 5760
TCP_PORT_STRIDE = 10
UDP_BASE_PORT = 14540
UDP_PORT_STRIDE = 1
DEFAULT_BIND_ADDRESS = "127.0.0.1"


MAX_VEHICLES = 254
"""System ids are one byte and 255 is the GCS, so one MAVLink network holds at most 254 vehicles."""


def system_id_for_index(index: int) -> int:
    """Vehicle ``index`` (0-based) has MAVLink system id ``index + 1``."""
    return index + 1


def index_for_system_id(system_id: int) -> int:
    """The 0-based vehicle index of a MAVLink system id."""
    return system_id - 1


def tcp_port(index: int, base_port: int = TCP_BASE_PORT) -> int:
    """TCP port served by vehicle ``index`` (ArduPilot SITL convention: 5760 + 10·i)."""
    return base_port + TCP_PORT_STRIDE * index


def udp_port(index: int, base_port: int = UDP_BASE_PORT) -> int:
    """UDP port vehicle ``index`` sends to (PX4 offboard convention: 14540 + i)."""
    return base_port + UDP_PORT_STRIDE * index


class CopterMode(IntEnum):
    """ArduPilot Copter custom mode numbers that the SITL implements."""

    GUIDED = 4  # follows SET_ATTITUDE_TARGET; holds position until the first setpoint
    LOITER = 5  # holds position
    RTL = 6  # climbs or keeps altitude, flies home, lands
    LAND = 9  # descends and disarms on the ground


# Parameters the GCS reads from a vehicle to scale its commands. Real autopilots have no such
# parameters; for them the mission file gives the values.
PARAM_MASS_KG = "VEH_MASS_KG"
PARAM_MAX_THRUST_N = "VEH_THR_MAX_N"

# Default stream rates in Hz, by message name. The control-rate messages go out once per control
# period in lockstep (50 Hz with the default 20 ms period): what the GCS reads every step
# (LOCAL_POSITION_NED, ATTITUDE) and what its metrics integrate (SERVO_OUTPUT_RAW, the energy).
# ATTITUDE_QUATERNION and GLOBAL_POSITION_INT are for other ground stations and maps (nothing of
# ours reads them): at the control rate they cost every vehicle two frames a step to send, frame
# and log, so they stream at 10 Hz, a rate that also divides every control rate WIND's does.
DEFAULT_MESSAGE_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 50.0,
    "ATTITUDE_QUATERNION": 10.0,
    "LOCAL_POSITION_NED": 50.0,
    "GLOBAL_POSITION_INT": 10.0,
    "GPS_RAW_INT": 5.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "HOME_POSITION": 0.2,
    "SERVO_OUTPUT_RAW": 50.0,  # motor outputs, PWM 1000 + 1000·ω/ω_max; the GCS's energy metric
    "WIND": 10.0,  # the wind the vehicle flies in (ardupilotmega message)
}

# The GCS's own HEARTBEAT to each vehicle, seconds apart: MAVLink's 1 Hz, which ArduPilot's GCS
# failsafe and PX4's data-link loss watch for.
GCS_HEARTBEAT_PERIOD_S = 1.0

# REQUEST_DATA_STREAM groups (MAV_DATA_STREAM ids) and the messages each one sets, after
# ArduPilot's grouping; MAV_DATA_STREAM_ALL (0) sets every message of every group.
DATA_STREAM_MESSAGES: dict[int, tuple[str, ...]] = {
    1: ("GPS_RAW_INT",),  # RAW_SENSORS
    2: ("SYS_STATUS", "EXTENDED_SYS_STATE", "GPS_RAW_INT"),  # EXTENDED_STATUS
    3: ("SERVO_OUTPUT_RAW",),  # RC_CHANNELS
    6: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),  # POSITION
    10: ("ATTITUDE", "ATTITUDE_QUATERNION"),  # EXTRA1
    12: ("WIND",),  # EXTRA3
}

# MAV_CMD_COMPONENT_ARM_DISARM param2 value that forces arming or disarming (ArduPilot's magic).
FORCE_ARM_MAGIC = 21196

# ---- Added by sitl-io: how the built-in SITL identifies itself, and ArduPilot names it offers ----
# HEARTBEAT cannot tell our SITL from ArduCopter (both say MAV_AUTOPILOT_ARDUPILOTMEGA), so the
# SITL's AUTOPILOT_VERSION carries this vendor/product pair; a GCS checks both fields. The fields
# hold a board's USB vendor and product ids (flight controllers report their USB ids, e.g. vendors
# 0x1209 pid.codes, 0x2DAE CubePilot, 0x3162 Holybro; simulators commonly 0). USB-IF never assigns
# vendor id 0xFFFF, so no certified board reports it, and the product id spells "SG" (swarm-gcs),
# which makes the pair doubly unlikely on a real autopilot.
SITL_VENDOR_ID = 0xFFFF
SITL_PRODUCT_ID = 0x5347

PARAM_HOVER_THRUST = "MOT_THST_HOVER"
"""ArduPilot's hover throttle; the SITL offers it read-only as the normalised collective thrust
that carries the vehicle's weight (m·g / max thrust, SET_ATTITUDE_TARGET's thrust scale)."""
