#!/usr/bin/env bash
# The main job, headless, on the simulated cell. Sets up .venv if needed, then:
#   1. the chamfer experiment offline (all methods, all scenarios), beside the cells at
#      SCHED_IDLE (it takes only the CPU the real-time cell leaves)     -> OUT/chamfer/
#   2. the free-form cell: a craftsman demonstrates raster passes over the coated part (paint
#      2 mm on the left half, 1 mm on the right, over putty; he presses harder on the thick
#      paint) while the recorder records one bag per pass; the surface encoder encodes them;
#      grinds between start-goal pairs that cross the demonstrated passes run in closed loop
#      (1 kHz stepper, 125 Hz impedance controller), each recorded to an execution bag; then a
#      coverage of a band across both halves with the encoded force and with one constant force
#      (the baseline), and what each removed (Preston's law)       -> OUT/surface_cell/
#   3. the chamfer cell: one demonstration of the edge, recorded in a lockstep cell (with
#      --overlap at low priority beside the free-form cell's grinds), reproduced with geo and
#      with quat                                                         -> OUT/chamfer_cell/
#      and offline, beside them at SCHED_IDLE, each method fitted to that demonstration cut
#      0-0.4 s later at its start (geo-dmp experiment demo-cuts)    -> OUT/demo_cuts/
#   4. the report: markdown + JSON + PNGs; with --videos also one short video per kind of
#      grind (across the paint step, the encoded-force coverage, the geo chamfer: about 70 s
#      more, which takes the main job past 10 minutes here)              -> OUT/report/
# Usage: scripts/demo.sh [OUT] [--passes N] [--coverage-width M] [--skip-offline] [--skip-surface] [--lockstep]
#          [--videos] [--overlap]
# The chamfer's demonstration is always recorded in a lockstep cell (simulated time waits for
# the controller; see scripts/cell_up.sh): its timing, which the time-based Quat-DMP follows,
# is then the same in every run, whatever the load. Where its recording begins varies with the
# service call's latency; the stepper learns it from the tool's first motion on (trim_still),
# which pins that. Everything else runs in real time, as a real arm runs; --lockstep runs every
# cell in lockstep (the grinds' results then do not depend on the machine's load either).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
source "$root/scripts/env.sh"
out="$root/out/demo" passes=7 cov_width=0.045 offline=1 surface=1 lockstep=() with_videos=0 overlap=0
while [ $# -gt 0 ]; do
  case $1 in
    --lockstep) lockstep=(--lockstep); shift ;;
    --videos) with_videos=1; shift ;;
    --overlap) overlap=1; shift ;;
    --passes) passes=$2; shift 2 ;;
    --coverage-width) cov_width=$2; shift 2 ;;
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
# (With the views: every execution bag opens in Foxglove with the part, the plan and the tool.)
topics="joint_states,ft_sensor/wrench,tool_pose,sim/tool_pose,grind/desired_pose,grind/desired_wrench,joint_commands,clock"
topics="$topics,surface/marker,grind/reference_path,grind/tool_markers"
domain=$(( $$ % 90 + 5 ))
cells=()
failed=()  # --failed NAME=REASON for the report: each grind that did not complete, and why
# The last line a failed step printed on stderr (its reason), or 'did not complete'.
reason_of() { local r=""; [ ! -s "$1" ] || r=$(grep -v '^[[:space:]]*$' "$1" | tail -n 1 || true); echo "${r:-did not complete}"; }
batch=()  # PIDs of the offline work running beside the cells
# Offline work (the chamfer experiment, the removal model) runs beside the cells at SCHED_IDLE:
# it takes only the CPU the real-time cell leaves (the cell's loops run at SCHED_FIFO).
# Only ever run in the background ('idle_bg CMD &'): it execs, so the PID in batch is the
# command's own and the cleanup's kill reaches it (a Ctrl-C left the offline experiment running).
idle_bg() { if command -v chrt > /dev/null; then exec chrt -i 0 "$@"; else exec nice -n 19 "$@"; fi; }
cleanup() {
  for c in "${cells[@]}"; do "$s/cell_down.sh" "$c" 2>/dev/null || true; done
  for p in "${batch[@]}"; do kill "$p" 2>/dev/null || true; done
}
trap 'say "interrupted"; cleanup; exit 130' INT TERM
trap cleanup EXIT

# The chamfer's demonstration, in a lockstep cell on a domain of its own (simulated time waits
# for its controller: the same trajectory whatever the load). Prints the bag's path. With
# --overlap it runs at low priority (niceness 19, no real-time loops) beside the free-form
# cell's grinds, on the CPU the real-time cell leaves (about 30 s sooner done); on this VM 2 of
# the 4 runs with it had a real-time fault in the free-form cell while it ran (demoU5: a 15.8 N
# spike at RTF 0.988; demoU6: both coverages' set-points stalled 85-99 ms), neither of the two
# without it (suggestive, not proof: host stalls come and go), so it is not the default.
ccell="$out/chamfer_cell"
rm -rf "$ccell"
cells+=("$ccell")
beside=()
[ "$overlap" = 0 ] || beside=(--low-priority)
chamfer_demo() {
  "$s/cell_up.sh" "$ccell" --part chamfer --tool pen --domain "$(( domain + 1 ))" --record-topics "$topics" \
    --lockstep "${beside[@]}" --demo-param pattern:=chamfer
  local rc=0
  "$s/record_demos.sh" "$ccell" --passes 1 --retries 2 || rc=$?
  "$s/cell_down.sh" "$ccell"
  return "$rc"
}
demo_bag="" demo_pid=""
start_chamfer_demo() { chamfer_demo > "$out/chamfer_demo.txt" 2> "$out/chamfer_demo.log" & demo_pid=$!; }
# Once the chamfer's demonstration is done (or, with --wait, when it is), its bag and, beside the
# cells at SCHED_IDLE, how much each method depends on where the recording began.
collect_chamfer_demo() {
  [ -n "$demo_pid" ] || return 0
  [ "${1:-}" = --wait ] || ! kill -0 "$demo_pid" 2>/dev/null || return 0
  if ! wait "$demo_pid"; then
    say "   the chamfer's demonstration failed (see $out/chamfer_demo.log):"; tail -n 5 "$out/chamfer_demo.log" >&2
    exit 1
  fi
  demo_pid="" demo_bag=$(head -n 1 "$out/chamfer_demo.txt")
  say "   the chamfer's demonstration (lockstep) is done: $(basename "$demo_bag")"
  idle_bg geo-dmp experiment demo-cuts "$demo_bag" --out "$out/demo_cuts" > "$out/demo_cuts.log" 2>&1 &
  batch+=($!)
}

if [ "$offline" = 1 ]; then
  say "1/4 chamfer experiment (offline, beside the cells) -> $out/chamfer"
  idle_bg geo-dmp experiment chamfer --out "$out/chamfer" > "$out/chamfer.log" 2>&1 &
  offline_pid=$!
  batch+=("$offline_pid")
fi

if [ "$surface" = 1 ]; then
say "2/4 free-form cell: coated part, disc tool"
cell="$out/surface_cell"
rm -rf "$cell"
cells+=("$cell")
# The craftsman's passes run along y, across the boundary between the paint halves.
# The encoder, the generator and the stepper start up with the cell's own nodes (not beside the
# first demonstrated pass: three processes importing beside it once starved its 125 Hz stream
# for 64 ms and the controller retracted); their services are waited for before the encoding.
"$s/cell_up.sh" "$cell" --part coated --tool disc --domain "$domain" --record-topics "$topics" "${lockstep[@]}" \
  --demo-param "n_passes:=$passes" --demo-param "direction:='y'" \
  --with surface_encoder --with-param "surface_encoder:demo_dir:=$cell/demos" \
  --with-param "surface_encoder:model_path:=$cell/surface_model.npz" \
  --with trajectory_generator --with-param trajectory_generator:edge_margin:=0.0 \
  --with dmp_stepper --with-param dmp_stepper:method:=geo --with-param dmp_stepper:tool_frame:=tool_disc_tcp
say "   demonstrating $passes passes (one bag each)"
mkdir -p "$cell/demos"
"$s/record_demos.sh" "$cell" --passes "$passes" --retries 2 | while read -r bag; do mv "$bag" "$cell/demos/"; echo "   $(basename "$bag")" >&2; done
[ "$overlap" = 0 ] || start_chamfer_demo
( source "$cell/env.sh"; python -m geo_dmp_ros.tools.wait_for --quiet --timeout 60 \
    --services /surface_encoder/encode /trajectory_generator/plan_grind /dmp_stepper/start )
say "   encoding"
( source "$cell/env.sh"; python -m geo_dmp_ros.tools.call_trigger /surface_encoder/encode --timeout 300 >&2 )
mkdir -p "$cell/grinds" "$cell/coverage" "$cell/removal"
# Start-goal pairs in part-local (x, y), m, and the coverage band's first pass and box.
python - "$cell/pairs.txt" "$cell/band.txt" "$cov_width" <<'EOF'
import sys
from geo_dmp_ros.core.parts import get_freeform_part
part = get_freeform_part("coated")
xc, yc, _ = part.center
w = float(sys.argv[3])
with open(sys.argv[1], "w") as fh:
    # The raster lines run along y at x = -40, -12, 17, 45, 73, 102, 130 mm (7 passes; the arm
    # reaches x = 0.56-0.73 m), y = -130-130 mm; the paint steps at y = 0.
    for name, a, b in (("across", (-0.03, 0.05), (0.12, 0.05)), ("diagonal", (-0.02, -0.08), (0.11, 0.08)),
                       ("between_lines", (0.031, -0.09), (0.031, 0.09))):
        pa, pb = part.point(xc + a[0], yc + a[1]), part.point(xc + b[0], yc + b[1])
        fh.write(name + " " + " ".join(f"{v:.5f}" for v in (*pa, *pb)) + "\n")
with open(sys.argv[2], "w") as fh:
    # The band: passes along +y at x = 75 mm, then every 15 mm towards -x (the left of +y) over
    # w, across both halves; and its box (world) for the removal figures.
    pa, pb = part.point(xc + 0.075, yc - 0.12), part.point(xc + 0.075, yc + 0.12)
    box = (xc + 0.075 - w, yc - 0.12, xc + 0.075, yc + 0.12)
    fh.write(" ".join(f"{v:.5f}" for v in (*pa, *pb)) + "\n" + " ".join(f"{v:.5f}" for v in box) + "\n")
EOF
while read -r name x0 y0 z0 x1 y1 z1; do
  say "   grind $name"
  # grind.sh's stderr goes to the terminal as before and to a file, for the reason if it fails.
  err="$cell/logs/grind_$name.stderr"
  if bag=$( { "$s/grind.sh" "$cell" "$x0" "$y0" "$z0" "$x1" "$y1" "$z1" < /dev/null \
              2>&1 1>&3 3>&- | tee "$err" >&2; } 3>&1 ); then
    mv "$bag" "$cell/grinds/$name"
  else
    failed+=(--failed "$name=$(reason_of "$err")")
    say "   grind $name did not complete (see $cell/logs/); clearing any controller fault and going on"
    ( source "$cell/env.sh"; python -m geo_dmp_ros.tools.call_trigger /impedance_controller/reset_fault >&2 ) || true
  fi
  collect_chamfer_demo
done < "$cell/pairs.txt"
read -r bx0 by0 bz0 bx1 by1 bz1 < <(sed -n 1p "$cell/band.txt")
read -r box_x0 box_y0 box_x1 box_y1 < <(sed -n 2p "$cell/band.txt")
for mode in field mean; do
  say "   coverage of a $cov_width m band across both halves, force: $mode"
  log="$cell/logs/coverage_$mode.log"
  # The client records the coverage itself: its log's first line names the bag.
  if ( source "$cell/env.sh"
       geo-dmp grind --coverage --step-over 0.015 --start "$bx0" "$by0" "$bz0" --goal "$bx1" "$by1" "$bz1" \
         --width "$cov_width" --force "$mode" --record < /dev/null > "$log" 2>&1 ); then
    mv "$(sed -n 's/^recording to //p' "$log" | head -n 1)" "$cell/coverage/$mode"
    idle_bg geo-dmp removal "$cell/coverage/$mode" --part coated --model "$cell/surface_model.npz" \
      --box "$box_x0" "$box_y0" "$box_x1" "$box_y1" --out "$cell/removal/$mode" > "$cell/logs/removal_$mode.log" 2>&1 &
    batch+=($!)
  else
    failed+=(--failed "coverage_$mode=$(reason_of "$log")")
    say "   the $mode coverage did not complete (see $log); going on"
    ( source "$cell/env.sh"; python -m geo_dmp_ros.tools.call_trigger /impedance_controller/reset_fault >&2 ) || true
  fi
  collect_chamfer_demo
done
"$s/cell_down.sh" "$cell"
fi

say "3/4 chamfer cell: C-shaped part, pen tool"
[ -n "$demo_bag" ] || [ -n "$demo_pid" ] || { say "   demonstrating the edge (in lockstep)"; start_chamfer_demo; }
collect_chamfer_demo --wait
mkdir -p "$ccell/grinds"
for method in geo quat; do
  # A fresh cell for each run: the pass winds the arm 270 degrees about the tool axis, and
  # the way back to the start would take the short way round into joint 7's limit.
  run="$ccell/$method"
  cells+=("$run")
  say "   reproducing with $method"
  # The stepper starts (and learns) with the cell: started afterwards, its start-up kept the pass
  # waiting 3.3 s after the arm was above the edge (demoU5).
  "$s/cell_up.sh" "$run" --part chamfer --tool pen --domain "$domain" --record-topics "$topics" "${lockstep[@]}" \
    --with dmp_stepper --with-param "dmp_stepper:method:=$method" --with-param "dmp_stepper:demo_bag:=$demo_bag" \
    --with-param dmp_stepper:tool_frame:=tool_pen_tcp
  # The tool records the hover and the pass itself (its output's first line names the bag) and
  # waits for the stepper's service while the arm moves; its stderr also goes to a file, for the
  # reason if it fails.
  ( source "$run/env.sh"
    if { python -m geo_dmp_ros.tools.reproduce_in_cell --demo-bag "$demo_bag" --stepper /dmp_stepper \
           --tool-frame tool_pen_tcp --record 2>&1 1>&3 3>&- | tee "$run/reproduce.stderr" >&2; } 3> "$run/reproduce.out"
    then
      mv "$(sed -n 's/^recording to //p' "$run/reproduce.out" | head -n 1)" "$ccell/grinds/$method"
    else
      say "   $method did not complete the pass"
    fi
    sed '/^recording to /d' "$run/reproduce.out" >&2 )
  [ -d "$ccell/grinds/$method" ] || failed+=(--failed "chamfer_$method=$(reason_of "$run/reproduce.stderr")")
  "$s/cell_down.sh" "$run"
done

say "4/4 report -> $out/report"
if [ "$offline" = 1 ] && ! wait "$offline_pid"; then
  say "   the offline chamfer experiment failed (see $out/chamfer.log)"
fi
for p in "${batch[@]}"; do wait "$p" 2>/dev/null || true; done  # the removals (a failed one: no removal.json)
chamfer_bags=()
for m in geo quat; do [ ! -d "$ccell/grinds/$m" ] || chamfer_bags+=("$ccell/grinds/$m"); done
surface_bags=()
# (Only bags that exist: with every surface grind failed, the glob would stay a literal pattern.)
[ "$surface" = 0 ] || for b in "$cell"/grinds/*; do [ ! -d "$b" ] || surface_bags+=("$b"); done
removal=() quality=() cuts=()
[ ! -f "$out/demo_cuts/demo_cuts.json" ] || cuts=(--demo-cuts "$out/demo_cuts")
[ "$surface" = 0 ] || for m in field mean; do
  [ ! -f "$cell/removal/$m/removal.json" ] || removal+=(--removal "coverage_$m=$cell/removal/$m")
done
if [ -d "$ccell/grinds/geo" ] && [ -d "$ccell/grinds/quat" ]; then
  geo-dmp chamfer-quality --geo "$ccell/grinds/geo" --quat "$ccell/grinds/quat" --out "$out/chamfer_quality" \
    > "$ccell/logs/chamfer_quality.log" 2>&1 && quality=(--chamfer-quality "$out/chamfer_quality") \
    || say "   chamfer quality failed (see $ccell/logs/chamfer_quality.log)"
fi
# With --videos, one short video per kind of grind, rendered once every cell is down (the cells
# ran alone): 320x240, played faster than real time.
videos=()
video() {  # video NAME BAG PART SPEED
  [ "$with_videos" = 1 ] && [ -d "$2" ] || return 0
  mkdir -p "$out/report/videos"
  if geo-dmp video "$2" --part "$3" --size 320x240 --speed "$4" --out "$out/report/videos/$1.mp4" \
      > "$out/report/videos/$1.log" 2>&1; then
    videos+=(--video "$1=$out/report/videos/$1.mp4")
  else
    say "   the video of $1 failed (see $out/report/videos/$1.log)"
  fi
}
[ "$with_videos" = 0 ] || say "   videos"
[ "$surface" = 0 ] || { video diagonal "$cell/grinds/diagonal" coated 2; video coverage_field "$cell/coverage/field" coated 8; }
video chamfer_geo "$ccell/grinds/geo" chamfer 2
geo-dmp report --out "$out/report" \
  --grinds "${surface_bags[@]}" --part coated \
  "${removal[@]}" "${quality[@]}" "${cuts[@]}" "${videos[@]}" \
  --chamfer "${chamfer_bags[@]}" \
  --chamfer-demo "$demo_bag" \
  --chamfer-experiment "$out/chamfer/results.json" \
  "${failed[@]}"
say "done: $out/report/report.md"
