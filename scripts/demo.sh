#!/usr/bin/env bash
# One command: set up the environment (idempotent) and run the main job, the full demo pipeline
# (record -> train -> translate -> replay -> report) into output/demo/. Resumable; see --help.
#   bash scripts/demo.sh [demo options...]
set -eo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
cd "$MO2MO_ROOT"
exec demo "$@"
