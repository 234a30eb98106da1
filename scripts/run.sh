#!/usr/bin/env bash
# The main job: one experiment end to end through the ROS graph, recorded and summarised.
#   scripts/run.sh                      default: computed torque at d = 0.1 s, 10 s, lockstep
#   scripts/run.sh --duration 5 --delay 0.15 --out runs/mine
#   scripts/run.sh --help               every option
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# Nothing this project runs may multicast off the machine (Jazzy's default range is SUBNET).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# shellcheck source=scripts/setup_env.sh
source "$ROOT/scripts/setup_env.sh"
cd "$ROOT"
exec "$PY" -m delay_tools run "$@"
