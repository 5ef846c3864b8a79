#!/bin/sh
# The Dockerfile's install steps (build stage), from /wheels when it holds wheels, else from the index.
#   hexlab-install uv VERSION    uv itself, in /opt/uv
#   hexlab-install deps          uv.lock's runtime dependencies into /app/.venv, less what never runs
#   hexlab-install project       the project, editable (so that assets/ beside it is found)
set -eu
offline() { ls /wheels/*.whl >/dev/null 2>&1; }
extras="--extra server --extra vp --extra optimise --extra cluster --extra report"  # the image's extras, once
case "$1" in
  uv)
    python3 -m venv /opt/uv
    if offline; then /opt/uv/bin/pip install --quiet --no-index --find-links /wheels "uv==$2"
    else /opt/uv/bin/pip install --quiet --disable-pip-version-check "uv==$2"; fi
    ln -s /opt/uv/bin/uv /usr/local/bin/uv ;;
  deps)
    if offline; then
      uv venv --quiet /app/.venv
      uv export --frozen --no-dev $extras --no-emit-project --no-header --quiet -o /tmp/requirements.txt
      uv pip install --quiet --python /app/.venv/bin/python --no-index --find-links /wheels --require-hashes \
        -r /tmp/requirements.txt
    else
      uv sync --frozen --no-dev $extras --no-install-project
    fi
    # what runs never reads: C++ headers (cmeel's 200 MB of boost, eigen, pinocchio) and test suites
    site=/app/.venv/lib/python3.11/site-packages
    rm -rf "$site/cmeel.prefix/include" "$site/pyarrow/include"
    find "$site" -depth -type d -name tests -exec rm -rf {} +
    find "$site" -name "*.a" -delete ;;
  project)
    if offline; then
      uv pip install --quiet --python /app/.venv/bin/python --no-index --find-links /wheels --no-deps -e /app
    else
      uv sync --frozen --no-dev $extras
    fi ;;
  *) echo "hexlab-install: unknown step $1" >&2; exit 2 ;;
esac
