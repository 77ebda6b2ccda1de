"""The ground-control service (``swarm-gcs serve``): the HTTP + WebSocket API and the live view."""
