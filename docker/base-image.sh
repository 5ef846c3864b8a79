#!/usr/bin/env bash
# Build a local base image for the hexlab Dockerfile: Debian bookworm (minbase) with Python 3.11.
#
#   docker/base-image.sh [TAG]        (default TAG: hexlab-base:bookworm)
#
# For Docker engines that cannot pull images (no registry reachable): the root file system is made
# with debootstrap from Debian's package archive and `docker import`ed. Idempotent: an existing TAG
# is kept, and concurrent runs wait for each other (flock). Needs root, debootstrap (installed with
# apt-get when missing) and a running Docker engine. An image of TAG built from another package
# list (its label org.hexlab.base) is rebuilt. Use the result with
#   HEXLAB_BASE_IMAGE=hexlab-base:bookworm docker compose up --build
set -euo pipefail

TAG=${1:-hexlab-base:bookworm}
# python3-venv: venv and ensurepip; libstdc++6, libgomp1, libquadmath0: what the manylinux wheels of
# pinocchio, coal and boost take from the system; passwd: useradd
PACKAGES=python3,python3-venv,libstdc++6,libgomp1,libquadmath0,ca-certificates,passwd

exec 9>"${TMPDIR:-/tmp}/hexlab-base-image.lock"
flock 9
if [ "$(docker image inspect -f '{{index .Config.Labels "org.hexlab.base"}}' "$TAG" 2>/dev/null)" = "$PACKAGES" ]; then
  echo "base image $TAG: present"
  exit 0
fi
if [ "$(id -u)" != 0 ]; then
  echo "docker/base-image.sh: building $TAG needs root (debootstrap)" >&2
  exit 1
fi
if ! command -v debootstrap >/dev/null 2>&1; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null
fi

ROOT=$(mktemp -d "${TMPDIR:-/tmp}/hexlab-base.XXXXXX")
trap 'rm -rf "$ROOT"' EXIT
start=$(date +%s)
# the mirror argument is left out: debootstrap uses Debian's default archive
debootstrap --variant=minbase --include="$PACKAGES" bookworm "$ROOT" >"$ROOT.log" 2>&1 || {
  tail -20 "$ROOT.log" >&2; rm -f "$ROOT.log"; exit 1; }
rm -f "$ROOT.log"
# what an image does not need: the package cache and lists, documentation, locales other than C
rm -rf "$ROOT"/var/cache/apt/archives/*.deb "$ROOT"/var/lib/apt/lists/* \
       "$ROOT"/usr/share/doc/* "$ROOT"/usr/share/man/* "$ROOT"/usr/share/info/* "$ROOT"/usr/share/locale/*
tar -C "$ROOT" --numeric-owner -c . | docker import \
  --change 'ENV LANG=C.UTF-8 PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  --change 'CMD ["python3"]' \
  --change "LABEL org.hexlab.base=$PACKAGES" \
  --message "Debian bookworm minbase with $PACKAGES (docker/base-image.sh)" - "$TAG" >/dev/null
echo "base image $TAG: built in $(( $(date +%s) - start )) s ($(docker image inspect -f '{{.Size}}' "$TAG" | awk '{printf "%.0f MB", $1/1e6}'))"
