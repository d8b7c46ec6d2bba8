#!/usr/bin/env bash
# Record demonstrations in a cell started by scripts/cell_up.sh. For each pass: move the tool
# above the pass's start, start the recorder, demonstrate, stop the recorder whatever
# happens: every pass from the one process of geo_dmp_ros.tools.record_demos, the recorder's
# two calls waiting 10 s at most, the others --timeout.
# A failed pass (or one whose recording lost tool_pose messages: stamps more than --max-gap
# apart, default 0.2 s) is given up, or with --retries, its bag deleted and the pass
# demonstrated again. Prints the bag paths (one a line, on stdout); progress goes to stderr.
# Usage: scripts/record_demos.sh RUN_DIR [--passes N] [--retries N] [--timeout SECONDS_PER_PASS]
#          [--max-gap SECONDS]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$here/env.sh"
usage() { sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
[ $# -ge 1 ] && [[ $1 != -* ]] || usage
run_dir=$1; shift
passes=1 retries=0 timeout=300 max_gap=0.2
while [ $# -gt 0 ]; do
  [ $# -ge 2 ] || usage
  case $1 in
    --passes) passes=$2 ;;
    --retries) retries=$2 ;;
    --timeout) timeout=$2 ;;
    --max-gap) max_gap=$2 ;;
    *) echo "record_demos: unknown option $1" >&2; usage ;;
  esac
  shift 2
done
[[ $passes =~ ^[1-9][0-9]*$ ]] || { echo "record_demos: --passes must be a positive integer" >&2; exit 2; }
[[ $retries =~ ^[0-9]+$ ]] || { echo "record_demos: --retries must be a non-negative integer" >&2; exit 2; }
[ -f "$run_dir/env.sh" ] || { echo "record_demos: no cell in $run_dir (scripts/cell_up.sh $run_dir first)" >&2; exit 1; }
source "$run_dir/env.sh"
exec python -m geo_dmp_ros.tools.record_demos --passes "$passes" --retries "$retries" --timeout "$timeout" \
  --max-gap "$max_gap"
