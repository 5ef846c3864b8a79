# hexlab: the REST API (:8000) and the live lab (:8080) in one container.
#   docker build -t hexlab .
#   docker run -p 8000:8000 -p 8080:8080 -v hexlab-data:/data hexlab
# Runtime dependencies only, installed from uv.lock exactly as `make lab` does (without the `dev` extra).
FROM python:3.11-slim

ARG UV_VERSION=0.13.14
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    UV_COMPILE_BYTECODE=1 \
    UV_LINK_MODE=copy \
    UV_NO_CACHE=1 \
    UV_PYTHON_DOWNLOADS=never \
    UV_PROJECT_ENVIRONMENT=/app/.venv \
    HEXLAB_DATA_DIR=/data

RUN pip install --no-cache-dir --disable-pip-version-check "uv==${UV_VERSION}"

WORKDIR /app

# 1. the locked third-party dependencies (a layer that survives source edits)
COPY pyproject.toml uv.lock README.md ./
RUN uv sync --frozen --no-dev --no-install-project

# 2. the project itself (hexlab engine, server, committed meshes)
COPY hexlab ./hexlab
COPY server ./server
COPY assets ./assets
RUN uv sync --frozen --no-dev

# 3. an unprivileged user owning only the data volume
RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin hexlab \
    && mkdir -p /data \
    && chown hexlab:hexlab /data
USER hexlab
ENV PATH="/app/.venv/bin:${PATH}"
VOLUME ["/data"]

EXPOSE 8000 8080

HEALTHCHECK --interval=30s --timeout=5s --start-period=40s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4).status == 200 else 1)"]

# SIGTERM (docker stop) shuts down cleanly: unfinished jobs are marked interrupted, the lab stops.
STOPSIGNAL SIGTERM
CMD ["hexlab", "serve", "--host", "0.0.0.0", "--data-dir", "/data"]
