#!/usr/bin/env bash
# Bring the simulated cell up: sim_bridge, impedance_controller, demo_recorder (bags into
# RUN_DIR/bags), demonstrator and grind_sequencer (~/grind, ~/cover, ~/cancel: it drives the
# trajectory_generator and dmp_stepper, started later with scripts/start_node.sh), plus any
# --with NODE, each a background process with its log in RUN_DIR/logs/<node>.log and its PID
# in RUN_DIR/pids/<node>.pid, on a ROS_DOMAIN_ID of its own (written to RUN_DIR/env.sh),
# discovery on this machine. Returns once the nodes are up. Each node gets config/<node>.yaml
# (its parameters' defaults, listed), then the options below.
# The nodes run at niceness --nice (default -10, where permitted): the simulation and the
# controllers are real-time loops, and a busy machine otherwise starves them.
# --lockstep: simulated time advances only when the controller's command for the cycle has
# come (and it waits for the stepper's set-points); every stamp is simulated time and the
# nodes time everything by those stamps, so a grind's result does not depend on the load.
# --with NODE starts one more node with the cell (its start-up beside the cell's own; waited
# for until its parameter services are up), --with-param NODE:NAME:=VALUE gives it a parameter.
# --low-priority (with --lockstep): the nodes at niceness 19 and normal scheduling (no
# SCHED_FIFO loops), so a lockstep cell runs beside a real-time one on the CPU it leaves; its
# result does not depend on how much that is, only its duration (its wall-clock watchdogs
# wait longer: config/low_priority.yaml).
# --profile NAME: the bridge presents, and the controller talks to, the driver of
# config/profiles/NAME.yaml (lbr_fri_ros2_stack: docs/real_arm.md).
#
# Usage: scripts/cell_up.sh RUN_DIR [--part gentle|curved|ridge|coated|chamfer] [--tool disc|pen]
#          [--domain N] [--with NODE]... [--with-param NODE:NAME:=VALUE]...
#          [--demo-param NAME:=VALUE]... [--profile NAME]
#          [--record-topics T1,T2,...] [--nice N] [--timeout SECONDS] [--lockstep [--low-priority]]
# Stop it with scripts/cell_down.sh RUN_DIR.
#
# (start_node.sh follows --lockstep. The nodes do not get use_sim_time: a /clock subscription
# is an executor callback at 125 Hz, which cost an idle stepper 6.8 % of a core against 0.8 %,
# and nothing in the cell needs rclpy's clock.)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$here/env.sh"
usage() { sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }

[ $# -ge 1 ] && [[ $1 != -* ]] || usage
run_dir=$1; shift
part=gentle tool="" domain=$(( $$ % 102 )) timeout="" topics="" niceness=-10
extra=() extra_params=() demo_params=() lockstep=0 profile="" low=0
while [ $# -gt 0 ]; do
  if [ "$1" = --lockstep ]; then lockstep=1; shift; continue; fi
  if [ "$1" = --low-priority ]; then low=1; shift; continue; fi
  [ $# -ge 2 ] || { [[ $1 = -h || $1 = --help ]] || echo "cell_up: $1 needs a value" >&2; usage; }
  case $1 in
    --part) part=$2 ;;
    --tool) tool=$2 ;;
    --domain) domain=$2 ;;
    --with) extra+=("$2") ;;
    --with-param) [[ $2 == *:*:=* ]] || { echo "cell_up: --with-param needs NODE:NAME:=VALUE, got '$2'" >&2; exit 2; }
      extra_params+=("$2") ;;
    --demo-param) demo_params+=(-p "$2") ;;
    --record-topics) topics=$2 ;;
    --profile) profile=$2 ;;
    --nice) niceness=$2 ;;
    --timeout) timeout=$2 ;;
    *) echo "cell_up: unknown option $1" >&2; usage ;;
  esac
  shift 2
done
case $part in gentle|curved|ridge|coated|chamfer) ;; *) echo "cell_up: unknown part '$part'" >&2; exit 2 ;; esac
[ -n "$tool" ] || { [ "$part" = chamfer ] && tool=pen || tool=disc; }
case $tool in disc|pen) ;; *) echo "cell_up: unknown tool '$tool' (disc or pen)" >&2; exit 2 ;; esac
[[ $domain =~ ^[0-9]+$ ]] && [ "$domain" -le 101 ] || { echo "cell_up: --domain must be 0-101" >&2; exit 2; }
[[ $niceness =~ ^-?[0-9]+$ ]] || { echo "cell_up: --nice must be an integer" >&2; exit 2; }
for np in "${extra_params[@]}"; do
  [[ " ${extra[*]} " == *" ${np%%:*} "* ]] || { echo "cell_up: --with-param for ${np%%:*}, which no --with starts" >&2; exit 2; }
done
# A real-time cell at low priority would miss its deadlines whenever the machine is busy.
[ "$low" = 0 ] || [ "$lockstep" = 1 ] || { echo "cell_up: --low-priority needs --lockstep" >&2; exit 2; }
low_args=()  # --low-priority: config/low_priority.yaml after every node's own parameters
if [ "$low" = 1 ]; then
  niceness=19 low_args=(--params-file "$here/../config/low_priority.yaml") timeout=${timeout:-180}
fi
timeout=${timeout:-60}  # s for the nodes to come up (a low-priority cell's start-up is starved too: 180)
profile_args=() wait_topics=(/tool_pose /ft_sensor/wrench)
if [ -n "$profile" ]; then
  f="$here/../config/profiles/$profile.yaml"
  [ -f "$f" ] || { echo "cell_up: no driver profile '$profile' ($(ls "$here/../config/profiles" | sed 's/\.yaml$//' | tr '\n' ' '))" >&2; exit 2; }
  profile_args=(--params-file "$f") wait_topics=(/tool_pose)  # the wrench is on the driver's topic
fi
if compgen -G "$run_dir/pids/*.pid" > /dev/null; then
  echo "cell_up: a cell is already up in $run_dir (scripts/cell_down.sh $run_dir first)" >&2; exit 1
fi

mkdir -p "$run_dir/logs" "$run_dir/pids" "$run_dir/bags"
run_dir="$(cd "$run_dir" && pwd)"
export ROS_DOMAIN_ID=$domain
{  # what a client needs to talk to this cell: its domain and DDS settings (env.sh's)
  printf 'export ROS_DOMAIN_ID=%s\nexport ROS_AUTOMATIC_DISCOVERY_RANGE=%s\n' "$domain" "$ROS_AUTOMATIC_DISCOVERY_RANGE"
  if [ -n "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ]; then
    printf 'export FASTRTPS_DEFAULT_PROFILES_FILE=%q\n' "$FASTRTPS_DEFAULT_PROFILES_FILE"
  fi
  printf 'export GEO_DMP_LOCKSTEP=%s\nexport GEO_DMP_LOW_PRIORITY=%s\n' "$lockstep" "$low"
} > "$run_dir/env.sh"
trap 'echo "cell_up: interrupted: bringing the cell down" >&2; "$here/cell_down.sh" "$run_dir"; exit 130' INT TERM

config="$here/../config"
prio=()  # raise the nodes' priority only where permitted (nice execs: the PID stays the node's)
if [ "$niceness" != 0 ] && [ "$(nice -n "$niceness" nice 2>/dev/null)" != "$(nice)" ]; then
  prio=(nice -n "$niceness")
fi
start() {  # start NAME COMMAND...: a background node with its log and PID file
  local name=$1; shift
  "${prio[@]}" "$@" "${low_args[@]}" > "$run_dir/logs/$name.log" 2>&1 &
  echo $! > "$run_dir/pids/$name.pid"
}
# Start the arm above the first demonstration pass.
q0="$(python -m geo_dmp_ros.tools.start_joints --part "$part" --tool "$tool")"
recorder_args=(-p "output_dir:=$run_dir/bags")
[ -z "$topics" ] || recorder_args+=(-p "topics:=[${topics}]")

# Lockstep: the bridge owns the simulated time (its stamps and /clock); the others follow it.
bridge_ls=() sim_time=()
if [ "$lockstep" = 1 ]; then bridge_ls=(-p lockstep:=true); sim_time=(-p lockstep:=true); fi
set -m  # job control: each node gets its own process group and does not ignore SIGINT
start sim_bridge sim_bridge --ros-args --params-file "$config/sim_bridge.yaml" "${profile_args[@]}" \
  -p "part:=$part" -p "tool:=$tool" -p "initial_joints:=$q0" "${bridge_ls[@]}"
start impedance_controller impedance_controller --ros-args \
  --params-file "$config/impedance_controller.yaml" "${profile_args[@]}" -p "tool:=$tool" "${sim_time[@]}"
start demo_recorder demo_recorder --ros-args --params-file "$config/demo_recorder.yaml" "${recorder_args[@]}"
start demonstrator demonstrator --ros-args --params-file "$config/demonstrator.yaml" -p "part:=$part" \
  -p "tool_frame:=tool_${tool}_tcp" "${demo_params[@]}" "${sim_time[@]}"
start grind_sequencer grind_sequencer --ros-args --params-file "$config/grind_sequencer.yaml" \
  -p "tool_frame:=tool_${tool}_tcp" "${sim_time[@]}"
for node in "${extra[@]}"; do
  args=(--ros-args)
  [ ! -f "$config/$node.yaml" ] || args+=(--params-file "$config/$node.yaml")
  for np in "${extra_params[@]}"; do [ "${np%%:*}" != "$node" ] || args+=(-p "${np#*:}"); done
  start "$node" "$node" "${args[@]}" "${sim_time[@]}"
done
set +m

extra_up=()  # a --with node is up once its parameter services are (rclpy makes them with the node)
for node in "${extra[@]}"; do extra_up+=("/$node/get_parameters"); done
echo "cell_up: waiting for the nodes (ROS_DOMAIN_ID=$domain, part $part, tool $tool)" >&2
if ! python -m geo_dmp_ros.tools.wait_for --quiet --timeout "$timeout" \
    --services /sim_bridge/reset /impedance_controller/enable /demo_recorder/start /demonstrator/demonstrate \
      /grind_sequencer/grind "${extra_up[@]}" \
    --topics "${wait_topics[@]}"; then
  for f in "$run_dir"/pids/*.pid; do
    kill -0 "$(cat "$f")" 2>/dev/null || { n=$(basename "$f" .pid); echo "--- $n died:" >&2; tail -n 15 "$run_dir/logs/$n.log" >&2; }
  done
  "$here/cell_down.sh" "$run_dir"
  exit 1
fi
echo "cell up in $run_dir: source $run_dir/env.sh to talk to it" >&2
