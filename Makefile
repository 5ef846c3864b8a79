# hexlab — the two commands of the README, each bootstraps .venv from uv.lock.
#   make lab    run the live lab (viser on :8080) and the REST API (:8000) on the book's robot
#   make test   install what the tests need (Python deps, Debian's chromium) and run every test
#   make bench  benchmarks: per-stage medians per time step
#   make docker-up    docker compose up without an image registry: local base image and wheelhouse
#   make docker-test  only the Docker test (make test runs it too; it skips where no engine answers)

PYTHON ?= python3
VENV := .venv
UV := $(PYTHON) -m uv
HOST ?= 127.0.0.1

BASE_IMAGE ?= hexlab-base:bookworm
COMPOSE ?= $(shell docker compose version >/dev/null 2>&1 && echo "docker compose" || echo docker-compose)

.PHONY: lab test bench browser lock clean docker-base docker-wheels docker-up docker-test

$(VENV)/.synced: pyproject.toml uv.lock
	$(PYTHON) -m uv --version >/dev/null 2>&1 || $(PYTHON) -m pip install --quiet --disable-pip-version-check uv
	$(UV) sync --frozen --extra dev
	touch $@

lab: $(VENV)/.synced
	$(VENV)/bin/hexlab serve --host $(HOST)

test: $(VENV)/.synced browser
	$(VENV)/bin/python -m pytest

bench: $(VENV)/.synced
	$(VENV)/bin/python -m bench

# Browser tests drive Debian's chromium through Playwright (no browser download).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	  else echo "browser tests need Debian's chromium: sudo apt-get install chromium"; fi; }

# Docker without a registry: a Debian bookworm base made with debootstrap (root) and the locked
# wheels downloaded on this machine; both are cached. With registry access `docker compose up
# --build` alone does it all.
docker-base:
	docker/base-image.sh $(BASE_IMAGE)

docker-wheels:
	docker/wheelhouse.sh

docker-up: docker-base docker-wheels
	HEXLAB_BASE_IMAGE=$(BASE_IMAGE) $(COMPOSE) up --build

docker-test: $(VENV)/.synced browser
	$(VENV)/bin/python -m pytest -m docker -rA

lock:
	$(UV) lock

clean:
	rm -rf $(VENV) .pytest_cache
