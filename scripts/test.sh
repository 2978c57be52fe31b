#!/usr/bin/env bash
# The test command: sets up (scripts/bootstrap.sh), then runs every test against the colcon
# install: test/unit (no ROS graph) and test/integration (the real executables as
# processes). `--unit` runs test/unit alone. Other arguments go to pytest. Exits non-zero
# when a test fails.
set -euo pipefail
cd "$(dirname "$0")/.."
folders=(test/unit test/integration)
if [ "${1:-}" = "--unit" ]; then
  folders=(test/unit)
  shift
fi
exec ./scripts/run.sh python -m pytest -q -p no:cacheprovider "${folders[@]}" "$@"
