#!/usr/bin/env bash
# Sets everything up (scripts/bootstrap.sh) and runs the simulation here: every experiment
# of the paper through the real node graph (agent, hwcomm, fake_odometry as processes on
# real topics), writing bags, plots and report.md to results/<date-time>/.
# Extra arguments go to the runner, e.g. --only fig8 --set delay=0.2 (see --help).
set -euo pipefail
cd "$(dirname "$0")/.."
exec ./scripts/run.sh install/cambada_motion/lib/cambada_motion/experiment \
    --out "results/$(date +%Y%m%d-%H%M%S)" "$@"
