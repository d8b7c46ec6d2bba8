#!/usr/bin/env bash
# The main job. Sets up .venv if needed, then runs the chamfer experiment (all methods, all
# scenarios) into OUT (default out/demo). Usage: scripts/demo.sh [OUT]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
source "$root/scripts/env.sh"
out="${1:-$root/out/demo}"
mkdir -p "$out"
echo "[demo] chamfer experiment -> $out/chamfer" >&2
geo-dmp experiment chamfer --out "$out/chamfer"
echo "[demo] report: $out/chamfer/results.md" >&2
