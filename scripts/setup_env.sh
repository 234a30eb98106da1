#!/usr/bin/env bash
# Create or update .venv (idempotent, quick when nothing changed) and export the ROS environment.
# Sourced by scripts/run.sh, scripts/test.sh and scripts/bench.sh.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$VENV/.delay_loop_installed"

pick_python() {
    for candidate in "${PYTHON:-}" python3.11 python3.12 python3.13 python3.10 python3; do
        [ -n "$candidate" ] || continue
        if command -v "$candidate" >/dev/null 2>&1 && "$candidate" - <<'PY' 2>/dev/null
import sys
sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 13) else 1)
PY
        then
            command -v "$candidate"
            return 0
        fi
    done
    echo "setup: need Python 3.10-3.13 (the ROS 2 Jazzy wheels are cp310-cp313)" >&2
    return 1
}

# Hash of everything that decides the environment's content.
want="$(cat "$ROOT/requirements.txt" "$ROOT/constraints.txt" \
        "$ROOT"/ros_ws/src/*/setup.py "$ROOT"/ros_ws/src/*/package.xml | sha256sum | cut -d' ' -f1)"

# The ROS wheels' bootstrapper re-executes Python with its own LD_LIBRARY_PATH; a guard variable
# inherited from another environment would skip that, so clear both before using our venv.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE || true

if [ ! -x "$VENV/bin/python" ]; then
    py="$(pick_python)"
    echo "setup: creating $VENV with $py" >&2
    "$py" -m venv "$VENV"
fi
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ]; then
    echo "setup: installing pinned requirements into $VENV (first use or requirements changed)" >&2
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        -r "$ROOT/requirements.txt" -c "$ROOT/constraints.txt"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
        --no-build-isolation \
        -e "$ROOT/ros_ws/src/delay_plant" -e "$ROOT/ros_ws/src/delay_controller" \
        -e "$ROOT/ros_ws/src/delay_tools"
    echo "$want" > "$STAMP"
fi

# Nothing this project runs may leave the machine; concurrent runs get their own domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 20 + $$ % 200 ))}"
export PYTHONUNBUFFERED=1
PY="$VENV/bin/python"
export PY
