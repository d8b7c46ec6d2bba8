#!/usr/bin/env bash
# Request one grind from START to GOAL (its grind_sequencer's ~/grind) in a cell brought up by
# scripts/cell_up.sh (with the surface_encoder, trajectory_generator and dmp_stepper nodes),
# recording the execution to a bag. Prints the bag path.
#
# Usage: scripts/grind.sh RUN_DIR X0 Y0 Z0 X1 Y1 Z1 [--no-record]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$here/env.sh"
[ $# -ge 7 ] || { sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
run_dir=$1; start=("$2" "$3" "$4"); goal=("$5" "$6" "$7"); shift 7
record=1
while [ $# -gt 0 ]; do
  case $1 in
    --no-record) record=0; shift ;;
    *) echo "grind: unknown option $1" >&2; exit 2 ;;
  esac
done
source "$run_dir/env.sh"
if [ "$record" = 0 ]; then
  geo-dmp grind --start "${start[@]}" --goal "${goal[@]}" >&2
  exit 0
fi
# The client starts and stops the recording itself (no service-call process before and after).
# Its output goes to stderr as it comes; the bag's path, once the grind succeeded, to stdout.
shopt -s lastpipe  # the loop runs in this shell: $bag survives it
bag=""
geo-dmp grind --start "${start[@]}" --goal "${goal[@]}" --record | while IFS= read -r line; do
  printf '%s\n' "$line" >&2
  [[ $line != "recording to "* ]] || bag=${line#recording to }
done
echo "$bag"
