#!/usr/bin/env bash
# One command: set up the environment (idempotent) and run the whole test suite, from the
# mo2mo_ros package folder as `colcon test` runs it (test paths are relative to it).
#   bash scripts/test.sh [pytest args...]      e.g. bash scripts/test.sh test/test_dtw.py (that file only)
set -eo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$MO2MO_ROOT/mo2mo_ros"
# no test path given: setup.cfg's testpaths (test/), the whole suite
exec python -m pytest -q -p no:cacheprovider "$@"
