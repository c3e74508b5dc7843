#!/usr/bin/env bash
# The demo: the paper's static-obstacle run, every service its own process over Zenoh.
# Writes runs/paper-static/{result.json,recording.rrd,trajectory.csv,logs/,config/}.
set -euo pipefail
. "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
sonarnav sim "${1:-paper-static}" --out "runs/${1:-paper-static}"
echo
echo "open the recording with:  .venv/bin/rerun runs/${1:-paper-static}/recording.rrd"
