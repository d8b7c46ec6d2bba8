"""The package builds with colcon into the `ros2 run` layout (lib/geo_dmp_ros/<exe> + ament index)."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
NODES = ["sim_bridge", "impedance_controller", "dmp_stepper", "trajectory_generator", "surface_encoder",
         "demo_recorder", "bag_player", "demonstrator", "grind_sequencer"]


@pytest.mark.skipif(shutil.which("colcon", path=str(Path(sys.executable).parent)) is None, reason="colcon not in the venv")
def test_colcon_build_gives_ros2_run_layout(tmp_path):
    src = tmp_path / "src" / "geo_dmp_ros"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "install", "log",
                                                             "__pycache__", "*.egg-info", "bags", "out", "runs"))
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}:{env['PATH']}"
    res = subprocess.run(
        ["colcon", "build", "--base-paths", str(tmp_path / "src"), "--build-base", str(tmp_path / "build"),
         "--install-base", str(tmp_path / "install")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    prefix = tmp_path / "install" / "geo_dmp_ros"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "geo_dmp_ros").is_file()
    assert (prefix / "share" / "geo_dmp_ros" / "package.xml").is_file()
    for exe in NODES + ["geo-dmp"]:
        path = prefix / "lib" / "geo_dmp_ros" / exe
        assert path.is_file() and os.access(path, os.X_OK), exe
    for node in NODES:  # each node's parameters file, where config_paths finds it
        assert (prefix / "share" / "geo_dmp_ros" / "config" / f"{node}.yaml").is_file(), node
    assert (prefix / "share" / "geo_dmp_ros" / "config" / "fastdds_localhost_udp.xml").is_file()  # dds_env's profile
    site = next((prefix / "lib").glob("python3*/site-packages"))
    env["PYTHONPATH"] = f"{site}:{env.get('PYTHONPATH', '')}"
    res = subprocess.run([str(prefix / "lib" / "geo_dmp_ros" / "geo-dmp"), "--help"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "reproduce" in res.stdout, res.stderr
