#!/usr/bin/env bash
# The main job, headless, on the simulated cell. Sets up .venv if needed, then:
#   1. the chamfer experiment offline (all methods, all scenarios)      -> OUT/chamfer/
#   2. the free-form cell: a craftsman demonstrates raster passes over the curved part while
#      the recorder records one bag per pass; the surface encoder encodes them; grinds between
#      start-goal pairs that cross the demonstrated passes run in closed loop (1 kHz stepper,
#      125 Hz impedance controller), each recorded to an execution bag  -> OUT/surface_cell/
#   3. the chamfer cell: one demonstration of the edge, reproduced with geo and with quat
#                                                                        -> OUT/chamfer_cell/
#   4. the report: markdown + JSON + PNGs                                -> OUT/report/
# Usage: scripts/demo.sh [OUT] [--passes N] [--skip-offline] [--skip-surface] [--lockstep]
# --lockstep runs every cell in lockstep (simulated time waits for the controller: the grinds'
# results do not depend on the machine's load; see scripts/cell_up.sh). The default is real
# time, as a real arm runs.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
source "$root/scripts/env.sh"
out="$root/out/demo" passes=5 offline=1 surface=1 lockstep=()
while [ $# -gt 0 ]; do
  case $1 in
    --lockstep) lockstep=(--lockstep); shift ;;
    --passes) passes=$2; shift 2 ;;
    --skip-offline) offline=0; shift ;;
    --skip-surface) surface=0; shift ;;
    -*) echo "demo: unknown option $1" >&2; exit 2 ;;
    *) out=$1; shift ;;
  esac
done
mkdir -p "$out"
out="$(cd "$out" && pwd)"
s="$root/scripts"
t0=$(date +%s)
say() { echo "[demo $(( $(date +%s) - t0 ))s] $*" >&2; }
topics="joint_states,ft_sensor/wrench,tool_pose,sim/tool_pose,grind/desired_pose,grind/desired_wrench,joint_commands,clock"
domain=$(( $$ % 90 + 5 ))
cells=()
failed=()  # --failed NAME=REASON for the report: each grind that did not complete, and why
# The last line a failed step printed on stderr (its reason), or 'did not complete'.
reason_of() { local r=""; [ ! -s "$1" ] || r=$(grep -v '^[[:space:]]*$' "$1" | tail -n 1 || true); echo "${r:-did not complete}"; }
cleanup() { for c in "${cells[@]}"; do "$s/cell_down.sh" "$c" 2>/dev/null || true; done; }
trap 'say "interrupted"; cleanup; exit 130' INT TERM
trap cleanup EXIT

if [ "$offline" = 1 ]; then
  say "1/4 chamfer experiment (offline) -> $out/chamfer"
  geo-dmp experiment chamfer --out "$out/chamfer" > "$out/chamfer.log"
fi

if [ "$surface" = 1 ]; then
say "2/4 free-form cell: curved part, disc tool"
cell="$out/surface_cell"
rm -rf "$cell"
cells+=("$cell")
"$s/cell_up.sh" "$cell" --part curved --tool disc --domain "$domain" --record-topics "$topics" "${lockstep[@]}"
"$s/start_node.sh" "$cell" surface_encoder -p "demo_dir:=$cell/demos" -p "model_path:=$cell/surface_model.npz"
"$s/start_node.sh" "$cell" trajectory_generator
"$s/start_node.sh" "$cell" dmp_stepper -p method:=geo -p tool_frame:=tool_disc_tcp
( source "$cell/env.sh"; python -m geo_dmp_ros.tools.wait_for --quiet --timeout 60 \
    --services /surface_encoder/encode /trajectory_generator/plan_grind /dmp_stepper/start )
say "   demonstrating $passes passes (one bag each)"
mkdir -p "$cell/demos"
"$s/record_demos.sh" "$cell" --passes "$passes" --retries 2 | while read -r bag; do mv "$bag" "$cell/demos/"; echo "   $(basename "$bag")" >&2; done
say "   encoding"
( source "$cell/env.sh"; python -m geo_dmp_ros.tools.call_trigger /surface_encoder/encode --timeout 300 >&2 )
mkdir -p "$cell/grinds"
# Start-goal pairs in part-local (x, y), m: across the demonstrated passes and diagonal.
python - "$cell/pairs.txt" <<'EOF'
import sys
from geo_dmp_ros.core.parts import get_freeform_part
part = get_freeform_part("curved")
xc, yc, _ = part.center
with open(sys.argv[1], "w") as fh:
    # The raster lines run along x at y = 0, +-65, +-130 mm, x = 0.56-0.73 m (the arm's reach).
    for name, a, b in (("across", (0.05, -0.09), (0.05, 0.09)), ("diagonal", (-0.02, -0.08), (0.11, 0.08)),
                       ("between_lines", (0.0, 0.0325), (0.12, 0.0325))):
        pa, pb = part.point(xc + a[0], yc + a[1]), part.point(xc + b[0], yc + b[1])
        fh.write(name + " " + " ".join(f"{v:.5f}" for v in (*pa, *pb)) + "\n")
EOF
while read -r name x0 y0 z0 x1 y1 z1; do
  say "   grind $name"
  # grind.sh's stderr goes to the terminal as before and to a file, for the reason if it fails.
  err="$cell/logs/grind_$name.stderr"
  if bag=$( { "$s/grind.sh" "$cell" "$x0" "$y0" "$z0" "$x1" "$y1" "$z1" --tool-frame tool_disc_tcp < /dev/null \
              2>&1 1>&3 3>&- | tee "$err" >&2; } 3>&1 ); then
    mv "$bag" "$cell/grinds/$name"
  else
    failed+=(--failed "$name=$(reason_of "$err")")
    say "   grind $name did not complete (see $cell/logs/); clearing any controller fault and going on"
    ( source "$cell/env.sh"; python -m geo_dmp_ros.tools.call_trigger /impedance_controller/reset_fault >&2 ) || true
  fi
done < "$cell/pairs.txt"
"$s/cell_down.sh" "$cell"
fi

say "3/4 chamfer cell: C-shaped part, pen tool"
ccell="$out/chamfer_cell"
rm -rf "$ccell"
cells+=("$ccell")
"$s/cell_up.sh" "$ccell" --part chamfer --tool pen --domain "$domain" --record-topics "$topics" "${lockstep[@]}" \
  --demo-param pattern:=chamfer
say "   demonstrating the edge"
demo_bag=$("$s/record_demos.sh" "$ccell" --passes 1 --retries 2)
"$s/cell_down.sh" "$ccell"
mkdir -p "$ccell/grinds"
for method in geo quat; do
  # A fresh cell for each run: the pass winds the arm 270 degrees about the tool axis, and
  # the way back to the start would take the short way round into joint 7's limit.
  run="$ccell/$method"
  cells+=("$run")
  say "   reproducing with $method"
  "$s/cell_up.sh" "$run" --part chamfer --tool pen --domain "$domain" --record-topics "$topics" "${lockstep[@]}"
  "$s/start_node.sh" "$run" dmp_stepper -p "method:=$method" -p "demo_bag:=$demo_bag" -p tool_frame:=tool_pen_tcp
  ( source "$run/env.sh"
    call() { python -m geo_dmp_ros.tools.call_trigger "$@"; }
    python -m geo_dmp_ros.tools.wait_for --quiet --timeout 60 --services /dmp_stepper/start
    bag=$(call /demo_recorder/start --timeout 10)
    ok=1
    # Its output goes to stderr as before; its stderr also to a file, for the reason if it fails.
    { python -m geo_dmp_ros.tools.reproduce_in_cell --demo-bag "$demo_bag" --stepper /dmp_stepper \
        --tool-frame tool_pen_tcp 2>&1 1>&3 3>&- | tee "$run/reproduce.stderr" >&2; } 3>&2 \
      || { ok=0; say "   $method did not complete the pass"; }
    call /demo_recorder/stop --timeout 10 > /dev/null
    [ "$ok" = 0 ] || mv "$bag" "$ccell/grinds/$method" )
  [ -d "$ccell/grinds/$method" ] || failed+=(--failed "chamfer_$method=$(reason_of "$run/reproduce.stderr")")
  "$s/cell_down.sh" "$run"
done

say "4/4 report -> $out/report"
chamfer_bags=()
for m in geo quat; do [ ! -d "$ccell/grinds/$m" ] || chamfer_bags+=("$ccell/grinds/$m"); done
surface_bags=()
# (Only bags that exist: with every surface grind failed, the glob would stay a literal pattern.)
[ "$surface" = 0 ] || for b in "$cell"/grinds/*; do [ ! -d "$b" ] || surface_bags+=("$b"); done
geo-dmp report --out "$out/report" \
  --grinds "${surface_bags[@]}" --part curved \
  --chamfer "${chamfer_bags[@]}" \
  --chamfer-experiment "$out/chamfer/results.json" \
  "${failed[@]}"
say "done: $out/report/report.md"
