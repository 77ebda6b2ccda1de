"""Pure numerical core of the simulator: dynamics, mixer, autopilot, wind and world."""
