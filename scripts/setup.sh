#!/usr/bin/env bash
# Create .venv at the repository root (once) and install geo_dmp_ros editable with pinned
# dependencies. Later runs only check that the venv is complete.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
stamp="$venv/.geo_dmp_ros_installed"
want="$(cat "$root/setup.py" "$root/constraints.txt" | sha256sum | cut -d' ' -f1)"

if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && "$venv/bin/python" -c "import geo_dmp_ros, rclpy, mujoco, pinocchio" 2>/dev/null; then
  exit 0
fi

py="${PYTHON:-python3}"
"$py" -c 'import sys; assert sys.version_info >= (3, 10), "Python 3.10+ needed"'
[ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
echo "[setup] installing geo_dmp_ros and its pinned dependencies into $venv" >&2
# pip's notes about this machine's local wheel folders are noise: keep only real problems.
quiet() { "$@" 2>&1 | { grep -vE "WARNING: Location|BuildBackendWarning|warnings.warn|^\s*$|\*{10}|!!|Please be careful|name as your package|with strategy" || true; }; return "${PIPESTATUS[0]}"; }
quiet "$venv/bin/python" -m pip install -q --upgrade pip
quiet "$venv/bin/python" -m pip install -q -c "$root/constraints.txt" -e "$root[ros,test]"
echo "$want" > "$stamp"
echo "[setup] done" >&2
