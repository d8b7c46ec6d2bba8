"""The dependency direction: the core loads neither rclpy nor mujoco (nor pinocchio)."""
import pkgutil
import subprocess
import sys

import geo_dmp_ros.core


def test_core_is_ros_free_and_sim_free():
    mods = [m.name for m in pkgutil.walk_packages(geo_dmp_ros.core.__path__, "geo_dmp_ros.core.")]
    assert "geo_dmp_ros.core.skill" in mods
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
        "print(','.join(x for x in ('rclpy', 'mujoco', 'pinocchio') if x in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""
