#!/usr/bin/env bash
# Record the sample bags shipped in bags/ through the simulated cell (cell_up.sh,
# record_demos.sh, cell_down.sh): PASSES raster passes over a free-form part into
# OUT_DIR/<part>_raster/pass_<k>, and one chamfer pass into OUT_DIR/chamfer/edge. Only
# tool_pose and ft_sensor/wrench are recorded (what read_demo_bag needs), to keep them small.
#
# Usage: scripts/make_sample_bags.sh [OUT_DIR] [--part curved] [--passes 5] [--domain N]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$here/env.sh"
out="$here/../bags" part=curved passes=5 domain=$(( $$ % 102 ))
if [ $# -gt 0 ] && [[ $1 != -* ]]; then out=$1; shift; fi
while [ $# -gt 0 ]; do
  [ $# -ge 2 ] || { sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
  case $1 in
    --part) part=$2 ;;
    --passes) passes=$2 ;;
    --domain) domain=$2 ;;
    *) echo "make_sample_bags: unknown option $1" >&2; exit 2 ;;
  esac
  shift 2
done
work="$(mktemp -d)"
cell=""
trap '[ -z "$cell" ] || "$here/cell_down.sh" "$cell"' EXIT
trap 'echo "make_sample_bags: interrupted" >&2; exit 130' INT TERM

record() {  # record NAME PART PASSES BAG_NAME...: one cell session, bags moved to OUT_DIR/NAME
  local name=$1 p=$2 n=$3; shift 3
  cell="$work/$name"
  "$here/cell_up.sh" "$cell" --part "$p" --domain "$domain" --record-topics "tool_pose,ft_sensor/wrench"
  local bags
  bags=$("$here/record_demos.sh" "$cell" --passes "$n" --retries 3)
  "$here/cell_down.sh" "$cell"
  cell=""
  mkdir -p "$out/$name"
  for bag in $bags; do
    rm -rf "${out:?}/$name/$1"
    mv "$bag" "$out/$name/$1"
    echo "$out/$name/$1"
    shift
  done
}
record "${part}_raster" "$part" "$passes" $(seq -f "pass_%g" 1 "$passes")
record chamfer chamfer 1 edge
rm -rf "$work"
