#!/usr/bin/env bash
# Stop the nodes of a cell started by scripts/cell_up.sh: SIGINT to each PID in RUN_DIR/pids,
# up to 5 s for them to exit, then SIGTERM, then SIGKILL. Signals only those PIDs (and only
# while they still run the node named by the PID file); removes the PID files.
#
# Usage: scripts/cell_down.sh RUN_DIR
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$here/env.sh"
[ $# -eq 1 ] || { sed -n '2,6p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
pid_dir="$1/pids"

running() {  # running PID NAME: the process exists, is no zombie, and runs NAME
  local st
  st=$(awk '/^State:/ {print $2}' "/proc/$1/status" 2>/dev/null) || return 1
  [ -n "$st" ] && [ "$st" != Z ] && tr '\0' ' ' < "/proc/$1/cmdline" 2>/dev/null | grep -q -- "$2"
}
alive() {  # the PIDs of the PID files still running (alive names: their nodes' names)
  local f
  for f in "$pid_dir"/*.pid; do
    [ -f "$f" ] || continue
    if running "$(cat "$f")" "$(basename "$f" .pid)"; then
      if [ "${1:-}" = names ]; then basename "$f" .pid; else cat "$f"; fi
    else rm -f "$f"; fi
  done
}
wait_gone() {  # wait_gone SECONDS: until no node runs; fails on timeout
  local end=$(( $(date +%s%N) + $1 * 1000000000 ))
  while [ -n "$(alive)" ]; do
    [ "$(date +%s%N)" -lt "$end" ] || return 1
    sleep 0.1
  done
}

pids=$(alive)
[ -n "$pids" ] || { echo "cell_down: nothing running in $1" >&2; exit 0; }
for sig in INT TERM KILL; do
  pids=$(alive)
  [ -n "$pids" ] || break
  [ "$sig" = INT ] || echo "cell_down: sending SIG$sig to $(echo $pids) ($(echo $(alive names)))" >&2
  kill -s "$sig" $pids 2>/dev/null || true
  case $sig in INT) wait_gone 5 ;; TERM) wait_gone 3 ;; KILL) wait_gone 2 ;; esac || true
done
left=$(alive)
[ -z "$left" ] || { echo "cell_down: still running: $left" >&2; exit 1; }
echo "cell_down: stopped" >&2
