# syntax=docker/dockerfile:1
# The swarmplan agent image: one agent per container (see deploy/README.md, sitl/README.md).
#   docker build -t swarmplan:0.1.0 .
#   docker run swarmplan:0.1.0 --mission M.yaml --id uav1 --vehicle udpin://0.0.0.0:14540 --zenoh Z.json5
# The same image runs the project's simulated vehicle: --entrypoint swarmplan-vehicle.

# One exact pin for both stages; bump deliberately (and rebuild) for security updates.
ARG PYTHON_IMAGE=python:3.11.13-slim-bookworm

# --- builder: the project's wheel plus a wheel of every dependency ------------------------
FROM ${PYTHON_IMAGE} AS builder
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1
WORKDIR /src
COPY pyproject.toml README.md ./
# The lock's versions (exported by `make lock`), for every dependency and the build backend.
COPY requirements/constraints.txt requirements/constraints.txt
ENV PIP_CONSTRAINT=/src/requirements/constraints.txt
COPY agent/ agent/
COPY planners/ planners/
COPY sitl/ sitl/
COPY deploy/ deploy/
RUN pip wheel --wheel-dir /wheels .

# --- runtime: installs the wheels offline; no compilers, no sources, no pip cache ------------
FROM ${PYTHON_IMAGE} AS runtime
LABEL org.opencontainers.image.title="swarmplan" \
      org.opencontainers.image.description="Onboard mission agent for cooperative UAV swarms" \
      org.opencontainers.image.licenses="Apache-2.0"
ENV PYTHONUNBUFFERED=1 \
    PYTHONFAULTHANDLER=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    SWARMPLAN_HEALTH_FILE=/run/swarmplan/healthy
RUN --mount=type=bind,from=builder,source=/wheels,target=/wheels \
    pip install --no-cache-dir --no-index --find-links /wheels /wheels/swarmplan-*.whl
# A fixed non-root uid (runAsNonRoot-friendly), in dialout for a serial link to PX4.
RUN useradd --system --uid 10001 --user-group --groups dialout \
        --home-dir /var/lib/swarmplan --no-create-home --shell /usr/sbin/nologin swarmplan \
    && install -d -o swarmplan -g swarmplan -m 0750 /var/lib/swarmplan /run/swarmplan
USER 10001:10001
WORKDIR /var/lib/swarmplan
# Zenoh (tcp) and the MAVLink API link from PX4 (udp, 14540 + instance).
EXPOSE 7447/tcp 14540/udp
# Healthy while the agent's event loop keeps touching $SWARMPLAN_HEALTH_FILE (agent/runtime/sdnotify.py).
HEALTHCHECK --interval=15s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-m", "agent.runtime.sdnotify", "--check", "--max-age", "30"]
ENTRYPOINT ["swarmplan", "run"]
