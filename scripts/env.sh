# Source this: the project's venv on PATH, ament index lookups, DDS on this machine only.
_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export VIRTUAL_ENV="$_root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# DDS on this machine only, over UDP loopback and not Fast DDS's shared memory (a node restarted
# after a SIGKILL can stay deaf with it: geo_dmp_ros/dds_env.py); a range or a profile already
# chosen (a real cell across machines: SUBNET, ROS_STATIC_PEERS) is kept.
if [ -z "${ROS_AUTOMATIC_DISCOVERY_RANGE:-}" ]; then
  if [ -n "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ]; then
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
  else
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
    export FASTRTPS_DEFAULT_PROFILES_FILE="$_root/config/fastdds_localhost_udp.xml"
  fi
fi
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
unset _root
