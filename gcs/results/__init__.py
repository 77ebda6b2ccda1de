"""A run's records and results: tlogs, telemetry read back, metrics and figures."""
