# docker compose up --build    REST API on http://localhost:8000/api/v1, live lab on http://localhost:8080
# Without an image registry: `make docker-up` (a local base image and wheelhouse, see docker/).
services:
  lab:
    build:
      context: .
      args:
        BASE_IMAGE: ${HEXLAB_BASE_IMAGE:-python:3.11-slim-bookworm}
    image: ${HEXLAB_IMAGE:-hexlab:latest}
    init: true                 # reaps the job worker processes' zombies, forwards signals
    ports:
      - "${HEXLAB_BIND:-127.0.0.1}:${HEXLAB_PORT:-8000}:8000"       # REST API
      - "${HEXLAB_BIND:-127.0.0.1}:${HEXLAB_LAB_PORT:-8080}:8080"   # live lab (viser)
    volumes:
      - hexlab-data:/data      # job store (jobs.sqlite) and result files
    environment:
      HEXLAB_DATA_DIR: /data
      # host names clients use for the REST API (comma separated); loopback names when empty
      HEXLAB_ALLOWED_HOSTS: ${HEXLAB_ALLOWED_HOSTS:-}
    mem_limit: ${HEXLAB_MEMORY:-3g}   # server, two job workers, the lab's scenes and request parsing
    stop_signal: SIGTERM
    stop_grace_period: 20s     # running job items get a few seconds to finish
    restart: unless-stopped

volumes:
  hexlab-data:
