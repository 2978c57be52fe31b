#!/usr/bin/env bash
# The test command: sets up (scripts/bootstrap.sh), then runs every test against the colcon
# install. Extra arguments go to pytest. Exits non-zero when a test fails.
set -euo pipefail
cd "$(dirname "$0")/.."
exec ./scripts/run.sh python -m pytest -q -p no:cacheprovider test "$@"
