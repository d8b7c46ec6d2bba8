#!/usr/bin/env bash
# The whole test suite: sets up .venv if needed, then runs pytest. Extra args go to pytest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
source "$root/scripts/env.sh"
cd "$root"
exec python -m pytest -q -p no:cacheprovider "$@"
