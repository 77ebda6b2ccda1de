"""What crosses a boundary: mission schema, zenoh keys and codec, frames and units, MAVLink profile."""
