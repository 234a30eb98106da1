#!/usr/bin/env bash
# Set up on first use, then run the whole test suite (unit, in-process graph, multi-process).
#   scripts/test.sh                 everything
#   scripts/test.sh -k launcher     pytest arguments pass through
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=scripts/setup_env.sh
source "$ROOT/scripts/setup_env.sh"
cd "$ROOT"

cleanup() {
    # Fast DDS leaves shared-memory segments behind after a SIGKILL; remove stale ones.
    "$ROOT/.venv/bin/fastdds" shm clean >/dev/null 2>&1 || true
}
trap cleanup EXIT
cleanup

set +e
"$PY" -m pytest "$@"
status=$?
set -e
if [ "$status" -eq 5 ]; then
    echo "test.sh: pytest collected no tests - that is a failure" >&2
    exit 1
fi
exit "$status"
