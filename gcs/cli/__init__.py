"""The ``swarm-gcs`` command line."""
