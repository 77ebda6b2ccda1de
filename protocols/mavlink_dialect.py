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

__all__ = ["mavlink", "mavutil"]
