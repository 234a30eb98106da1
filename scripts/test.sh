#!/usr/bin/env bash
# Set up on first use, then run the whole test suite (unit, in-process graph, multi-process).
#   scripts/test.sh                 everything
#   scripts/test.sh -k launcher     pytest arguments pass through
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# Nothing this project runs may multicast off the machine (Jazzy's default range is SUBNET).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# shellcheck source=scripts/setup_env.sh
source "$ROOT/scripts/setup_env.sh"
cd "$ROOT"

cleanup() {
    # Fast DDS leaves shared-memory segments behind after a SIGKILL; remove stale ones.
    "$ROOT/.venv/bin/fastdds" shm clean >/dev/null 2>&1 || true
}
trap cleanup EXIT
cleanup

# JavaScript MCAP reader used by the viewer-compatibility test (npm registry, pinned lock file).
JS="$ROOT/tests/js"
if command -v npm >/dev/null 2>&1; then
    if [ ! -d "$JS/node_modules" ] || [ "$JS/package-lock.json" -nt "$JS/node_modules/.package-lock.json" ]; then
        echo "test.sh: installing the JS reader's packages (npm ci)" >&2
        (cd "$JS" && npm ci --no-audit --no-fund --loglevel=error)
    fi
else
    echo "test.sh: npm not found; the JS reader test will fail" >&2
fi

# Small dense eigenproblems (LMI certificates, DDE spectra) are faster single-threaded on 2 cores.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"

# Static checks first (seconds): lint + import order (ruff.toml), types (mypy.ini). The
# dependency contract (.importlinter) runs inside pytest (tests/test_architecture.py).
# DELAY_LOOP_SKIP_STATIC=1 skips them (e.g. while iterating on one test).
if [ "${DELAY_LOOP_SKIP_STATIC:-0}" != 1 ]; then
    "$ROOT/.venv/bin/ruff" check --quiet "$ROOT" || { echo "test.sh: ruff found problems" >&2; exit 1; }
    "$PY" -m mypy --config-file "$ROOT/mypy.ini" -p delay_plant -p delay_controller -p delay_tools \
        || { echo "test.sh: mypy found problems" >&2; exit 1; }
fi

set +e
"$PY" -m pytest "$@"
status=$?
set -e
if [ "$status" -eq 5 ]; then
    echo "test.sh: pytest collected no tests - that is a failure" >&2
    exit 1
fi
exit "$status"
