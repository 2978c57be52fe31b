#!/usr/bin/env bash
# Sets everything up (scripts/bootstrap.sh) and runs the simulation here: agent, hwcomm and
# fake_odometry as separate processes on real topics, one goal 3 m away with a half turn.
# Extra arguments go to the demo (see --help).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/bootstrap.sh
set +u
. scripts/env.sh
set -u
exec install/cambada_motion/lib/cambada_motion/demo "$@"
