# The built-in SITL and the ground-control service as two containers on the compose network: the
# service flies docker/missions/compose-diamond.yaml, whose vehicles are the SITL container's
# (tcp:sitl:5760 + 10*i). Commands: docker/README.md. The service's page is on the host at
# http://127.0.0.1:8470/ (its control token: SWARM_GCS_TOKEN, or the one it prints: `docker compose
# logs gcs`).
name: swarm-gcs
services:
  sitl:
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE: ${SWARM_GCS_BASE:-swarm-gcs-base:bookworm}
    image: swarm-gcs:local
    command: ["sitl", "--count", "4", "--world", "/opt/swarm-gcs/docker/compose-world.json",
              "--clock", "lockstep", "--bind", "0.0.0.0", "--tcp-base-port", "5760"]
  gcs:
    image: swarm-gcs:local
    depends_on: [sitl]
    command: ["serve", "--bind", "0.0.0.0:8470", "--runs", "/runs",
              "--missions", "/opt/swarm-gcs/docker/missions"]
    environment:
      SWARM_GCS_TOKEN: ${SWARM_GCS_TOKEN:-}
    ports: ["127.0.0.1:8470:8470"]
    volumes: ["runs:/runs"]
volumes:
  runs: {}
