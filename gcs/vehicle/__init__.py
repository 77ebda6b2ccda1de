"""The vehicle-facing boundary: one MAVLink link per vehicle, its router, and what differs
between autopilots."""
