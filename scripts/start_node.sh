#!/usr/bin/env bash
# Start one more node in a cell brought up by scripts/cell_up.sh: a background process on the
# cell's ROS_DOMAIN_ID, log in RUN_DIR/logs/NODE.log, PID in RUN_DIR/pids/NODE.pid (so
# scripts/cell_down.sh stops it too). config/NODE.yaml is applied first when it exists. In a
# cell brought up with --lockstep the node gets lockstep:=true (it follows the simulated time),
# with --low-priority niceness 19 and config/low_priority.yaml (as the cell's nodes).
#
# Usage: scripts/start_node.sh RUN_DIR NODE [-p NAME:=VALUE]... [--name NAME]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$here/env.sh"
[ $# -ge 2 ] || { sed -n '2,6p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
run_dir=$1 node=$2; shift 2
[ -f "$run_dir/env.sh" ] || { echo "start_node: no cell in $run_dir" >&2; exit 1; }
source "$run_dir/env.sh"
name=$node
args=(--ros-args)
[ ! -f "$here/../config/$node.yaml" ] || args+=(--params-file "$here/../config/$node.yaml")
[ "${GEO_DMP_LOCKSTEP:-0}" != 1 ] || args+=(-p lockstep:=true)
prio=()
[ "${GEO_DMP_LOW_PRIORITY:-0}" != 1 ] || { args+=(--params-file "$here/../config/low_priority.yaml"); prio=(nice -n 19); }
while [ $# -gt 0 ]; do
  case $1 in
    -p) args+=(-p "$2"); shift 2 ;;
    --name) name=$2; args+=(-r "__node:=$2"); shift 2 ;;
    *) echo "start_node: unknown option $1" >&2; exit 2 ;;
  esac
done
[ ! -f "$run_dir/pids/$name.pid" ] || ! kill -0 "$(cat "$run_dir/pids/$name.pid")" 2>/dev/null \
  || { echo "start_node: $name is already running" >&2; exit 1; }
set -m
"${prio[@]}" "$node" "${args[@]}" > "$run_dir/logs/$name.log" 2>&1 &
echo $! > "$run_dir/pids/$name.pid"
