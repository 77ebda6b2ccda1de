"""The mission run: the supervisor, the built-in SITL process and the epoch timeline."""
