# swarm-gcs as an image: the package installed in a virtual environment on Debian bookworm's Python
# 3.11, the `swarm-gcs` command as the entry point (the compose file picks the subcommand).
#
# BASE is any Debian bookworm image: debian:bookworm-slim from a registry by default. Without a
# registry, make one locally from Debian's own packages and name it (docker/README.md, "A base
# image without a registry"):
#   debootstrap --variant=minbase bookworm /tmp/rootfs http://deb.debian.org/debian
#   tar -C /tmp/rootfs -c . | docker import - swarm-gcs-base:bookworm
#   docker build --build-arg BASE=swarm-gcs-base:bookworm ...   (compose: SWARM_GCS_BASE=...)
ARG BASE=debian:bookworm-slim
FROM ${BASE}
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends python3 python3-venv ca-certificates \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/swarm-gcs
COPY pyproject.toml README.md ./
COPY protocols protocols
COPY sitl sitl
COPY gcs gcs
# docker/wheels/, when present, holds every dependency as a wheel (made on the host with `pip wheel
# --wheel-dir docker/wheels . setuptools>=77`, setuptools for the build): the image then installs
# without reaching an index (a build network that cannot verify the index's certificate, or none).
COPY docker/.gitignore docker/wheels* /wheels/
RUN python3 -m venv /opt/venv \
    && if ls /wheels/*.whl >/dev/null 2>&1; then \
         /opt/venv/bin/pip install --no-cache-dir --no-index --find-links /wheels . ; \
       else /opt/venv/bin/pip install --no-cache-dir . ; fi \
    && rm -rf /wheels
COPY missions missions
COPY docker/missions docker/missions
COPY docker/compose-world.json docker/compose-world.json
ENV PATH=/opt/venv/bin:$PATH PYTHONUNBUFFERED=1
EXPOSE 8470
ENTRYPOINT ["swarm-gcs"]
CMD ["serve", "--bind", "0.0.0.0:8470", "--runs", "/runs", "--missions", "/opt/swarm-gcs/docker/missions"]
