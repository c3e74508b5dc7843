#!/usr/bin/env bash
# The whole test suite: unit tests of the cores, the in-process scenario runs, and the
# multi-process tests over a real Zenoh router on loopback.
set -euo pipefail
. "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
export XDG_CONFIG_HOME="${XDG_CONFIG_HOME:-$(mktemp -d)}"
# one OpenBLAS thread, as every sonarnav process runs (tools/cli.py): the in-process runs and
# study workers in the test process are not slowed by threads spinning against each other
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
exec python -m pytest "$@"
