#!/usr/bin/env bash
# Sets up (scripts/bootstrap.sh), enters the environment (scripts/env.sh) and runs the
# command given, from the repository root: what scripts/test.sh and scripts/simulate.sh
# share. Example: ./scripts/run.sh install/cambada_motion/lib/cambada_motion/demo
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/bootstrap.sh
set +u
. scripts/env.sh
set -u
exec "$@"
