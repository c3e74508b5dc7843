#!/usr/bin/env bash
# The whole test suite: unit tests of the cores, the in-process scenario runs, and the
# multi-process tests over a real Zenoh router on loopback.
set -euo pipefail
. "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
export XDG_CONFIG_HOME="${XDG_CONFIG_HOME:-$(mktemp -d)}"
exec python -m pytest "$@"
