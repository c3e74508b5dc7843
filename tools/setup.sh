#!/usr/bin/env bash
# Creates .venv (once) with the locked dependencies and sonarnav installed editable.
# Sourced by tools/demo.sh and tools/test.sh; needs python3 >= 3.11 with venv, and PyPI.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
if [ ! -x .venv/bin/python ] || ! cmp -s requirements.lock .venv/.installed-lock 2>/dev/null; then
  echo "setting up .venv (locked dependencies: requirements.lock)" >&2
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.lock
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e .
  cp requirements.lock .venv/.installed-lock
fi
# shellcheck disable=SC1091
. .venv/bin/activate
