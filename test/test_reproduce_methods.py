"""``reproduce_in_cell --methods geo quat``: two reproductions of the shipped chamfer
demonstration in one lockstep cell (scripts/cell_up.sh, the stepper started with it), the cell
reset between them. The second starts where the first did (the start configuration), the
controller's first command after the reset is where the arm is, and both press along the edge."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.io.bag_reader import read_columns

pytestmark = pytest.mark.cell

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "bags" / "chamfer" / "edge"


def _sh(*args, timeout: float = 240, env=None) -> subprocess.CompletedProcess:
    env = dict(env or os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.skipif(not DEMO.is_dir(), reason="bags/chamfer/edge not shipped")
def test_geo_then_quat_in_one_cell_reset_between(tmp_path, ros_domain):
    run = tmp_path / "cell"
    up = _sh(ROOT / "scripts/cell_up.sh", run, "--part", "chamfer", "--tool", "pen", "--domain", ros_domain,
             "--record-topics", "joint_states,ft_sensor/wrench,tool_pose,joint_commands", "--lockstep",
             "--with", "dmp_stepper", "--with-param", f"dmp_stepper:demo_bag:={DEMO}",
             "--with-param", "dmp_stepper:tool_frame:=tool_pen_tcp", timeout=300)
    try:
        assert up.returncode == 0, up.stderr
        env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain),
                   GEO_DMP_LOCKSTEP="1")
        out = _sh(sys.executable, "-m", "geo_dmp_ros.tools.reproduce_in_cell", "--demo-bag", DEMO, "--methods",
                  "geo", "quat", "--tool-frame", "tool_pen_tcp", "--record", env=env, timeout=600)
        assert out.returncode == 0, out.stdout + out.stderr
        lines = out.stdout.splitlines()
        assert any(s.startswith("geo: reproduced: ") for s in lines), out.stdout
        assert any(s.startswith("quat: reproduced: ") for s in lines), out.stdout
        bags = {s.split(":", 1)[0]: Path(s.split("recording to ", 1)[1]) for s in lines if ": recording to " in s}
        assert set(bags) == {"geo", "quat"}, out.stdout
        log = (run / "logs" / "dmp_stepper.log").read_text()
        assert "geo pass complete" in log and "quat pass complete" in log, log[-2000:]
    finally:
        down = _sh(ROOT / "scripts/cell_down.sh", run, timeout=60)
        assert down.returncode == 0, down.stderr

    cols = {m: read_columns(b, {"joint_states": ["position"], "joint_commands": ["position"],
                                "ft_sensor/wrench": ["force"], "tool_pose": ["position", "orientation"]})
            for m, b in bags.items()}
    # Both recordings begin with the tool where the cell starts it: the geo one right after the
    # cell came up, the quat one after the reset (the pass itself ends 270 deg round the edge).
    # (The joints may differ a little in the arm's null space: the fresh cell's settled while it
    # came up.)
    pose0 = {m: (c["tool_pose"]["position"][0], c["tool_pose"]["orientation"][0]) for m, c in cols.items()}
    assert np.linalg.norm(pose0["geo"][0] - pose0["quat"][0]) < 5e-4, pose0
    assert abs(float(pose0["geo"][1] @ pose0["quat"][1])) > np.cos(np.radians(0.5) / 2), pose0
    assert np.linalg.norm(cols["geo"]["tool_pose"]["position"][-1] - pose0["geo"][0]) > 0.05, \
        "the geo pass should end far from where it began"
    for m, c in cols.items():
        # The controller's first command of the recording is where the arm is (no jump back to
        # where the previous pass ended), and no command steps further than the controller's limit.
        states, commands = c["joint_states"], c["joint_commands"]
        i = int(np.searchsorted(states.log_time_ns, commands.log_time_ns[0]))
        q_at = states["position"][min(i, len(states) - 1)]
        assert np.abs(commands["position"][0] - q_at).max() < 0.02, (m, commands["position"][0], q_at)
        assert np.abs(np.diff(commands["position"], axis=0)).max() < 0.02, m
        # Each pressed the edge (the demonstration's design force is 12 N) for most of the pass.
        fn = -c["ft_sensor/wrench"]["force"][:, 2]
        assert np.isfinite(fn).all() and (fn > 2.0).mean() > 0.5, (m, (fn > 2.0).mean())
