#!/usr/bin/env bash
# One command: set up the environment (idempotent) and run the whole test suite.
#   bash scripts/test.sh [pytest args...]
set -eo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$MO2MO_ROOT"
exec python -m pytest test -q -p no:cacheprovider "$@"
