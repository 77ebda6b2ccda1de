"""Built-in software-in-the-loop simulator: N quadrotors, each a MAVLink 2 vehicle."""
