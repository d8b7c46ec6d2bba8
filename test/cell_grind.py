"""What the tests that grind the shipped demonstration in a cell of their own share.

A cell brought up by ``scripts/cell_up.sh`` on the curved part, the recorder started and stopped
around the grind, and ``reproduce_in_cell`` reproducing ``bags/curved_raster/pass_3`` through the
cell's ``dmp_stepper`` (test_lockstep, test_host_stall).
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The demonstration every such grind reproduces.
DEMO = ROOT / "bags" / "curved_raster" / "pass_3"
#: What the recorder records: everything the grind's metrics read.
TOPICS = "ft_sensor/wrench,tool_pose,sim/tool_pose,grind/desired_pose,grind/desired_wrench,joint_commands,clock"
PY = [sys.executable, "-m"]


def sh(*args, timeout: float = 180, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run a command (this interpreter's bin directory first on PATH) and capture its output."""
    env = dict(env or os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=env)


def cell_env(domain: int, lockstep: bool = False) -> dict:
    """The environment of a process talking to the cell on ``domain``."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    if lockstep:
        env["GEO_DMP_LOCKSTEP"] = "1"
    return env


def start_recording(env: dict) -> Path:
    """``/demo_recorder/start``; the bag it records to."""
    rec = sh(*PY, "geo_dmp_ros.tools.call_trigger", "/demo_recorder/start", "--timeout", "10", env=env)
    assert rec.returncode == 0, rec.stderr
    return Path(rec.stdout.strip().splitlines()[-1])


def stop_recording(env: dict) -> None:
    stop = sh(*PY, "geo_dmp_ros.tools.call_trigger", "/demo_recorder/stop", "--timeout", "10", env=env)
    assert stop.returncode == 0, stop.stderr


#: The grind client: the approach, then the stepper's pass of DEMO (exit 0 when it completed).
REPRODUCE = [*PY, "geo_dmp_ros.tools.reproduce_in_cell", "--demo-bag", str(DEMO), "--stepper", "/dmp_stepper",
             "--tool-frame", "tool_disc_tcp"]
