"""One agent per vehicle: its steps, the process's step driver, the zenoh neighbour channel, and
how agents are hosted."""
