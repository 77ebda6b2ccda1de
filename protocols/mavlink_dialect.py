"""Loads pymavlink for MAVLink 2 with the ArduPilot dialect; import mavutil and the dialect from here.

pymavlink picks the wire version and dialect from environment variables when ``mavutil`` is first
imported, so the variables must be set before any other module imports it. Importing pymavlink
only through this module makes that order hold everywhere.
"""

import os

os.environ["MAVLINK20"] = "1"
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["frame_checksum", "mavlink", "mavutil"]


def _mcrf4xx_portable(data: bytes) -> int:
    return int(mavlink.x25crc(data).crc)


def _mcrf4xx_fast(data: bytes) -> int:
    return int(mavlink.mcrf4xx(data, 0xFFFF))


# CRC-16/MCRF4XX as MAVLink uses it: pymavlink's C version (fastcrc) when it has one.
_mcrf4xx = _mcrf4xx_fast if getattr(mavlink, "mcrf4xx", None) is not None else _mcrf4xx_portable


def frame_checksum(frame_body: bytes, crc_extra: int) -> int:
    """The checksum a MAVLink frame carries: over the frame from its length byte to the end of the
    payload (``frame_body``), then the message's CRC_EXTRA.

    For the framers that pack and check frames without pymavlink's per-byte parser (the SITL's
    telemetry and setpoints, the GCS link's undecoded frames).
    """
    return _mcrf4xx(frame_body + bytes((crc_extra,)))
