# hexlab: the REST API (:8000) and the live lab (:8080) in one container.
#   docker compose up --build   with network access: python:3.11-slim-bookworm, wheels from the package index
#   make docker-up              without a registry: a local Debian base (docker/base-image.sh) and the wheels
#                               downloaded beforehand (docker/wheelhouse.sh)
# Runtime dependencies only, exactly those of uv.lock without the `dev` extra.
ARG BASE_IMAGE=python:3.11-slim-bookworm

# ---- source: the project's files, gathered on the small base image ------------------------------
FROM ${BASE_IMAGE} AS source
COPY hexlab /app/hexlab
COPY server /app/server
COPY assets /app/assets

# ---- build: the virtual environment in /app/.venv -------------------------------------------------
FROM ${BASE_IMAGE} AS build
ARG UV_VERSION=0.13.14
ENV PYTHONDONTWRITEBYTECODE=1 UV_COMPILE_BYTECODE=1 UV_LINK_MODE=copy UV_NO_CACHE=1 UV_PYTHON_DOWNLOADS=never \
    UV_PROJECT_ENVIRONMENT=/app/.venv
WORKDIR /app
# docker/wheels/ holds the wheels when docker/wheelhouse.sh was run, else only its README
COPY docker/wheels/ /wheels/
COPY docker/install.sh /usr/local/bin/hexlab-install
# 1. the locked third-party dependencies (layers that survive source edits)
COPY pyproject.toml uv.lock README.md ./
RUN hexlab-install uv "${UV_VERSION}" && hexlab-install deps
# 2. the project itself (hexlab engine, server, committed meshes), installed editable in /app; its
# files come in one step from the `source` stage (each step on this large layer costs seconds)
COPY --from=source /app ./
RUN hexlab-install project

# ---- run: the same base with /app, as an unprivileged user ---------------------------------------
FROM ${BASE_IMAGE}
# the shared libraries the wheels of pinocchio and boost take from the system (python:slim lacks
# them; docker/base-image.sh includes them), and a user that owns only the data volume
RUN if ! ldconfig -p | grep -q libgomp.so.1 || ! ldconfig -p | grep -q libquadmath.so.0; then \
      apt-get update -qq && apt-get install -y -qq --no-install-recommends libgomp1 libquadmath0 >/dev/null \
      && rm -rf /var/lib/apt/lists/*; \
    fi \
    && useradd --create-home --uid 10001 --shell /usr/sbin/nologin hexlab \
    && mkdir -p /data \
    && chown hexlab:hexlab /data
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PATH="/app/.venv/bin:${PATH}" HEXLAB_DATA_DIR=/data
WORKDIR /app
USER hexlab
VOLUME ["/data"]
EXPOSE 8000 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=40s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4).status == 200 else 1)"]
# SIGTERM (docker stop) shuts down cleanly: unfinished jobs are marked interrupted, the lab stops.
STOPSIGNAL SIGTERM
CMD ["hexlab", "serve", "--host", "0.0.0.0", "--data-dir", "/data"]
# last: with no layer cache every step after a large layer pays a diff of the whole file tree
# (seconds each on fuse-overlayfs), so the image's settings come first and the files once, here
COPY --from=build /app /app

