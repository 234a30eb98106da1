#!/usr/bin/env bash
# Create or update .venv (idempotent, quick when nothing changed) and export the ROS environment.
# Sourced by scripts/run.sh, scripts/test.sh and scripts/bench.sh.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$VENV/.delay_loop_installed"

pick_python() {
    for candidate in "${PYTHON:-}" python3.11 python3.12 python3.13 python3; do
        [ -n "$candidate" ] || continue
        if command -v "$candidate" >/dev/null 2>&1 && "$candidate" - <<'PY' 2>/dev/null
import sys
sys.exit(0 if (3, 11) <= sys.version_info[:2] <= (3, 13) else 1)
PY
        then
            command -v "$candidate"
            return 0
        fi
    done
    echo "setup: need Python 3.11-3.13 (ROS 2 Jazzy wheels: cp310-cp313; the pinned numpy," \
         "scipy and cvxpy: >= 3.11)" >&2
    return 1
}

# Hash of everything that decides the environment's content.
want="$(cat "$ROOT/requirements.txt" "$ROOT/constraints.txt" \
        "$ROOT"/ros_ws/src/*/setup.py "$ROOT"/ros_ws/src/*/package.xml | sha256sum | cut -d' ' -f1)"

# The ROS wheels' bootstrapper re-executes Python with its own LD_LIBRARY_PATH; a guard variable
# or a library path inherited from another environment (e.g. /opt/ros) would skip or shadow
# that, so clear both before using our venv.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE LD_LIBRARY_PATH || true

# One set-up at a time per checkout (two first runs at once would both pip into .venv).
mkdir -p "$VENV"
exec {SETUP_LOCK}>"$VENV.lock"
flock "$SETUP_LOCK"
# The installers' own output goes to a log under .venv; a few lines here say what happens, and
# the log's tail is printed only if something fails.
LOG="$VENV/setup.log"
setup_step() {   # setup_step "what it does" command...: one progress line, output to $LOG
    local what="$1"; shift
    printf 'setup: %s ...' "$what" >&2
    local t0=$SECONDS
    if "$@" >>"$LOG" 2>&1; then
        printf ' done (%d s)\n' "$((SECONDS - t0))" >&2
    else
        printf ' FAILED\n' >&2
        echo "setup: the last lines of $LOG:" >&2
        tail -n 40 "$LOG" >&2
        return 1
    fi
}
if [ ! -x "$VENV/bin/python" ]; then
    py="$(pick_python)"
    : >"$LOG"
    echo "setup: first use: creating the virtual environment $VENV (Python: $py)" >&2
    setup_step "creating the venv" "$py" -m venv "$VENV"
fi
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ]; then
    started=$SECONDS
    echo "setup: installing the pinned requirements and the three packages into $VENV" \
         "(first use or requirements changed; full log: $LOG)" >&2
    setup_step "installing requirements.txt (pinned by constraints.txt)" \
        "$VENV/bin/python" -m pip install --disable-pip-version-check --no-input \
        -r "$ROOT/requirements.txt" -c "$ROOT/constraints.txt"
    setup_step "installing delay_plant, delay_controller, delay_tools (editable)" \
        "$VENV/bin/python" -m pip install --disable-pip-version-check --no-input --no-deps \
        --no-build-isolation \
        -e "$ROOT/ros_ws/src/delay_plant" -e "$ROOT/ros_ws/src/delay_controller" \
        -e "$ROOT/ros_ws/src/delay_tools"
    echo "$want" > "$STAMP"
    echo "setup: ready in $((SECONDS - started)) s" >&2
fi
flock -u "$SETUP_LOCK"

# Nothing this project runs may leave the machine. Concurrent runs get their own domain: unless
# ROS_DOMAIN_ID is set, the launcher (run.sh) reserves a free id and the test session (test.sh)
# a free block of 16, with flock'ed files under $TMPDIR/delay_loop_domains.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export PYTHONUNBUFFERED=1
PY="$VENV/bin/python"
export PY
