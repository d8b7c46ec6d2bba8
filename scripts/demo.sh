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
#      (the baseline), and what each removed (Preston's law); all five from one client
#      (geo-dmp grind --jobs OUT/surface_cell/jobs.txt)                  -> OUT/surface_cell/
#   3. the chamfer cell: one demonstration of the edge, recorded in a lockstep cell (with
#      --overlap at low priority beside the free-form cell's grinds), reproduced with geo and
#      with quat in one real-time cell, reset between them               -> OUT/chamfer_cell/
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
shopt -s lastpipe  # a pipeline's last command runs in this shell: the loops reading a client's lines keep their results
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
  for p in "${batch[@]}" ${quality_pid:-}; do kill "$p" 2>/dev/null || true; done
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
  # Two workers, each with one BLAS thread (its own threads would spread over both cores too):
  # it runs in what the reproductions leave and is often the main job's last piece of work.
  OPENBLAS_NUM_THREADS=1 idle_bg geo-dmp experiment demo-cuts "$demo_bag" --out "$out/demo_cuts" --workers 2 \
    > "$out/demo_cuts.log" 2>&1 &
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
# for 64 ms and the controller retracted).
"$s/cell_up.sh" "$cell" --part coated --tool disc --domain "$domain" --record-topics "$topics" "${lockstep[@]}" \
  --demo-param "n_passes:=$passes" --demo-param "direction:='y'" \
  --with surface_encoder --with-param "surface_encoder:demo_dir:=$cell/demos" \
  --with-param "surface_encoder:model_path:=$cell/surface_model.npz" \
  --with trajectory_generator --with-param trajectory_generator:edge_margin:=0.0 \
  --with dmp_stepper --with-param dmp_stepper:method:=geo --with-param dmp_stepper:tool_frame:=tool_disc_tcp
mkdir -p "$cell/grinds" "$cell/coverage" "$cell/removal"
# The jobs: the encoding of the demonstrations, then three start-goal pairs (part-local x, y
# turned into world points on the part) that cross the demonstrated passes, then the coverage
# band with the encoded force and with one constant force; and the band's box (world) for the
# removal figures.
python - "$cell/jobs.txt" "$cell/band_box.txt" "$cov_width" <<'EOF'
import sys
from geo_dmp_ros.core.parts import get_freeform_part
part = get_freeform_part("coated")
xc, yc, _ = part.center
w = float(sys.argv[3])
def ends(a, b):
    pa, pb = part.point(xc + a[0], yc + a[1]), part.point(xc + b[0], yc + b[1])
    return " ".join(f"{v:.5f}" for v in (*pa, *pb))
with open(sys.argv[1], "w") as fh:
    fh.write("encoding call /surface_encoder/encode timeout=300\n")
    # The raster lines run along y at x = -40, -12, 17, 45, 73, 102, 130 mm (7 passes; the arm
    # reaches x = 0.56-0.73 m), y = -130-130 mm; the paint steps at y = 0.
    for name, a, b in (("across", (-0.03, 0.05), (0.12, 0.05)), ("diagonal", (-0.02, -0.08), (0.11, 0.08)),
                       ("between_lines", (0.031, -0.09), (0.031, 0.09))):
        fh.write(f"{name} grind {ends(a, b)}\n")
    # The band: passes along +y at x = 75 mm, then every 15 mm towards -x (the left of +y) over
    # w, across both halves.
    for mode in ("field", "mean"):
        fh.write(f"coverage_{mode} cover {ends((0.075, -0.12), (0.075, 0.12))} width={w} step_over=0.015 "
                 f"force={mode}\n")
with open(sys.argv[2], "w") as fh:
    fh.write(" ".join(f"{v:.5f}" for v in (xc + 0.075 - w, yc - 0.12, xc + 0.075, yc + 0.12)) + "\n")
EOF
read -r box_x0 box_y0 box_x1 box_y1 < "$cell/band_box.txt"
say "   demonstrating $passes passes (one bag each)"
mkdir -p "$cell/demos"
# (No check for lost tool_pose messages here: the encoder's kernel fits learn no timing, and a
# hole of a host stall does them no harm, so a retry would only cost a pass's time.)
"$s/record_demos.sh" "$cell" --passes "$passes" --retries 2 --max-gap 0 | while read -r bag; do mv "$bag" "$cell/demos/"; echo "   $(basename "$bag")" >&2; done
[ "$overlap" = 0 ] || start_chamfer_demo
# One client process runs them all (a process per job spent ~3 s starting up and finding the
# cell before each); it clears the controller's fault after a failed job and goes on. Its lines
# 'job NAME: ...' come as things happen: each bag is moved (and a coverage's removal started
# beside) as soon as its job is done.
land() {  # land NAME BAG
  case $1 in
    coverage_*)
      local mode=${1#coverage_}
      mv "$2" "$cell/coverage/$mode"
      idle_bg geo-dmp removal "$cell/coverage/$mode" --part coated --model "$cell/surface_model.npz" \
        --box "$box_x0" "$box_y0" "$box_x1" "$box_y1" --out "$cell/removal/$mode" > "$cell/logs/removal_$mode.log" 2>&1 &
      batch+=($!) ;;
    *) mv "$2" "$cell/grinds/$1" ;;
  esac
}
declare -A job_bag=()
reported=()
( source "$cell/env.sh"; exec geo-dmp grind --jobs "$cell/jobs.txt" --record ) < /dev/null \
    2> >(tee "$cell/logs/jobs.stderr" >&2) | tee "$cell/logs/jobs.log" | while IFS= read -r line; do
  if [[ ! $line =~ ^job\ ([A-Za-z0-9_.-]+):\ (.*)$ ]]; then echo "   $line" >&2; continue; fi
  name=${BASH_REMATCH[1]} what=${BASH_REMATCH[2]}
  case $what in
    started)
      if [[ $name == encoding ]]; then
        say "   encoding"
      elif [[ $name == coverage_* ]]; then
        say "   coverage of a $cov_width m band across both halves, force: ${name#coverage_}"
      else
        say "   grind $name"
      fi ;;
    "recording to "*) job_bag[$name]=${what#recording to } ;;
    "done in "*) reported+=("$name"); echo "   $what" >&2; [ -z "${job_bag[$name]:-}" ] || land "$name" "${job_bag[$name]}" ;;
    "FAILED in "*)
      reported+=("$name"); failed+=(--failed "$name=${what#*: }")
      say "   $name did not complete: ${what#*: } (see $cell/logs/); going on" ;;
    *) echo "   $what" >&2 ;;
  esac
  collect_chamfer_demo
done || true  # a failed job is in failed (the client exits 1)
# A job the client never reported on (it died, or the cell did): failed, with its last words.
while read -r name _; do
  [[ " ${reported[*]} " == *" $name "* ]] || failed+=(--failed "$name=$(reason_of "$cell/logs/jobs.stderr")")
done < "$cell/jobs.txt"
"$s/cell_down.sh" "$cell"
fi

say "3/4 chamfer cell: C-shaped part, pen tool"
[ -n "$demo_bag" ] || [ -n "$demo_pid" ] || { say "   demonstrating the edge (in lockstep)"; start_chamfer_demo; }
collect_chamfer_demo --wait
mkdir -p "$ccell/grinds"
run="$ccell/reproductions"
cells+=("$run")
# One cell for both methods, reset between them: the pass winds the arm 270 degrees about the
# tool axis, and the way back to the start would take the short way round into joint 7's limit,
# so the tool disables the controller, resets the simulation and enables the controller again
# (a cell of its own per method cost ~9 s more). The stepper starts (and learns) with the cell:
# started afterwards, its start-up kept the pass waiting 3.3 s after the arm was above the edge
# (demoU5). Not brought up beside the demonstration's lockstep cell: lockstep keeps the
# simulation in step, not the recorder, which lost tool_pose samples to that start-up (a gap
# of 2.4 deg in one recording, demoV3, whose geo reproduction then stalled).
"$s/cell_up.sh" "$run" --part chamfer --tool pen --domain "$domain" --record-topics "$topics" "${lockstep[@]}" \
  --with dmp_stepper --with-param dmp_stepper:method:=geo --with-param "dmp_stepper:demo_bag:=$demo_bag" \
  --with-param dmp_stepper:tool_frame:=tool_pen_tcp &
up_pid=$!
# The tool starts beside the cell's start-up, once its env.sh is written, and waits for the
# stepper's services: started after it, its Python start-up and its discovery of the cell's
# nodes took 6 s before the first hover (demoC1).
while [ ! -s "$run/env.sh" ] && kill -0 "$up_pid" 2> /dev/null; do sleep 0.1; done
[ -s "$run/env.sh" ] || { wait "$up_pid" || true; say "   the chamfer cell did not come up"; exit 1; }
# The tool records each hover and pass itself ('METHOD: recording to PATH') and says how each
# ended ('METHOD: reproduced: ...' or 'METHOD: FAILED: ...'); its stderr also goes to a file.
say "   reproducing with geo (the cell coming up)"
declare -A chamfer_bag=()
( source "$run/env.sh"
  exec python -m geo_dmp_ros.tools.reproduce_in_cell --demo-bag "$demo_bag" --stepper /dmp_stepper \
    --methods geo quat --tool-frame tool_pen_tcp --record ) < /dev/null \
    2> >(tee "$run/reproduce.stderr" >&2) | tee "$run/reproduce.out" | while IFS= read -r line; do
  case $line in
    *": recording to "*) chamfer_bag[${line%%: *}]=${line#*: recording to } ;;
    *": reproduced: "*)
      echo "   $line" >&2; mv "${chamfer_bag[${line%%: *}]}" "$ccell/grinds/${line%%: *}"
      [[ $line != geo:* ]] || say "   reproducing with quat" ;;
    *": FAILED: "*)
      say "   ${line%%: *} did not complete the pass: ${line#*: FAILED: }"
      failed+=(--failed "chamfer_${line%%: *}=${line#*: FAILED: }")
      [[ $line != geo:* ]] || say "   reproducing with quat" ;;
    *) echo "   $line" >&2 ;;
  esac
done || true  # a failed reproduction is in failed (the tool exits 1)
wait "$up_pid" || { say "   the chamfer cell did not come up (see $run/logs/)"; exit 1; }
for method in geo quat; do  # one the tool never reported on (it died, or the cell did)
  [ -d "$ccell/grinds/$method" ] || [[ " ${failed[*]} " == *" chamfer_$method="* ]] \
    || failed+=(--failed "chamfer_$method=$(reason_of "$run/reproduce.stderr")")
done
"$s/cell_down.sh" "$run"

say "4/4 report -> $out/report"
# The chamfer's quality does not wait for the offline work still running (the demonstration's
# cuts, often): the cells are down, both cores are free.
quality_pid=""
if [ -d "$ccell/grinds/geo" ] && [ -d "$ccell/grinds/quat" ]; then
  geo-dmp chamfer-quality --geo "$ccell/grinds/geo" --quat "$ccell/grinds/quat" --out "$out/chamfer_quality" \
    > "$ccell/logs/chamfer_quality.log" 2>&1 &
  quality_pid=$!
fi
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
if [ -n "$quality_pid" ]; then
  if wait "$quality_pid"; then quality=(--chamfer-quality "$out/chamfer_quality")
  else say "   chamfer quality failed (see $ccell/logs/chamfer_quality.log)"; fi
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
