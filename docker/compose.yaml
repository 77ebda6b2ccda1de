# The built-in SITL, the ground-control service and the agents as four containers on the compose
# network, the "agents on other machines" shape: the service flies docker/missions/compose-diamond.yaml
# with agents "external" (it starts none), whose vehicles are the SITL container's
# (tcp:sitl:5760 + 10*i); agents-a flies vehicles 1 and 2, agents-b 3 and 4, each connected over
# zenoh to the service's endpoint (tls/gcs:7447). The channel crosses containers, so it is TLS with
# the swarm's own CA (docs/SECURITY.md): make docker/secrets/ first (docker/make-secrets.sh); without
# secrets the channel would listen on loopback only and the agents could not join. Commands:
# docker/README.md. The service's page is on the host at http://127.0.0.1:8470/ (its control token:
# SWARM_GCS_TOKEN, or the one it prints: `docker compose logs gcs`).
x-agents: &agents
  image: swarm-gcs:local
  # Started once the SITL serves its vehicles: an agent whose vehicle refuses the connection ends
  # at once (its preflight error), and a plain depends_on only orders the starts.
  depends_on:
    sitl: {condition: service_healthy}
    gcs: {condition: service_started}
  volumes: ["runs:/runs", "./secrets:/secrets:ro"]
services:
  sitl:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE: ${SWARM_GCS_BASE:-debian:bookworm-slim}
    image: swarm-gcs:local
    command: ["sitl", "--count", "4", "--world", "/opt/swarm-gcs/docker/compose-world.json",
              "--clock", "lockstep", "--bind", "0.0.0.0", "--tcp-base-port", "5760"]
    # Healthy once the last vehicle's port accepts a connection (the SITL binds them all before
    # it says "ready"); the probe connects and closes, which the SITL serves like any client.
    healthcheck:
      test: ["CMD", "python3", "-c", "import socket; socket.create_connection(('127.0.0.1', 5790), 2).close()"]
      interval: 2s
      timeout: 5s
      retries: 60
  gcs:
    image: swarm-gcs:local
    depends_on: [sitl]
    command: ["serve", "--bind", "0.0.0.0:8470", "--runs", "/runs",
              "--missions", "/opt/swarm-gcs/docker/missions"]
    environment:
      SWARM_GCS_TOKEN: ${SWARM_GCS_TOKEN:-}
    ports: ["127.0.0.1:8470:8470"]
    volumes: ["runs:/runs", "./secrets:/secrets:ro"]
  # Each waits (up to an hour) for a run of compose-diamond.yaml started with agents "external",
  # flies it, reports to the service and exits; its tlogs go to the shared volume, from which the
  # service moves them into the run's directory. `docker compose up agents-a agents-b` again for
  # the next run.
  agents-a:
    <<: *agents
    command: ["agent", "/opt/swarm-gcs/docker/missions/compose-diamond.yaml", "--vehicle", "1", "--vehicle", "2",
              "--zenoh-connect", "tls/gcs:7447", "--out", "/runs/agents-a", "--preflight-timeout", "3600"]
  agents-b:
    <<: *agents
    command: ["agent", "/opt/swarm-gcs/docker/missions/compose-diamond.yaml", "--vehicle", "3", "--vehicle", "4",
              "--zenoh-connect", "tls/gcs:7447", "--out", "/runs/agents-b", "--preflight-timeout", "3600"]
volumes:
  runs: {}
