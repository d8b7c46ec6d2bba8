#!/usr/bin/env bash
# The whole test suite: sets up .venv if needed, then runs pytest. Extra args go to pytest.
# --fast (first): the fast lane, without the multi-process cell tests and the slow ones
# (pytest -m "not cell and not slow"; markers in setup.cfg).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
lane=()
if [ "${1:-}" = --fast ]; then lane=(-m "not cell and not slow"); shift; fi
"$root/scripts/setup.sh"
source "$root/scripts/env.sh"
cd "$root"
exec python -m pytest -q -p no:cacheprovider "${lane[@]}" "$@"
