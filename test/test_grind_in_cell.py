"""The product end to end, each node its own process: encode the shipped demonstration bags,
plan a grind across the demonstrated passes, execute it in the simulated cell with the 1 kHz
stepper and the 125 Hz impedance controller while recording it, and measure the bag. The cell
runs in lockstep, so the grind's quality does not depend on the machine's load."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.experiments.cell_report import grind_metrics

pytestmark = pytest.mark.cell

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags" / "curved_raster"
TOPICS = "ft_sensor/wrench,tool_pose,sim/tool_pose,grind/desired_pose,grind/desired_wrench,joint_commands,clock"


def sh(*args, timeout=180):
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.skipif(not BAGS.is_dir(), reason="bags/curved_raster not shipped")
def test_plan_and_execute_a_short_grind_in_the_cell(tmp_path, ros_domain):
    run = tmp_path / "cell"
    up = sh(ROOT / "scripts/cell_up.sh", run, "--part", "curved", "--tool", "disc", "--domain", ros_domain,
            "--record-topics", TOPICS, "--lockstep", timeout=240)
    try:
        assert up.returncode == 0, up.stderr
        for node, params in (("surface_encoder", [f"demo_dir:={BAGS}", f"model_path:={run}/model.npz"]),
                             ("trajectory_generator", []),
                             ("dmp_stepper", ["tool_frame:=tool_disc_tcp"])):
            args = [ROOT / "scripts/start_node.sh", run, node]
            for p in params:
                args += ["-p", p]
            assert sh(*args).returncode == 0
        env_py = [sys.executable, "-m", "geo_dmp_ros.tools.wait_for", "--quiet", "--timeout", "90", "--services",
                  "/surface_encoder/encode", "/trajectory_generator/plan_grind", "/dmp_stepper/start"]
        env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
        assert subprocess.run(env_py, env=env, timeout=120).returncode == 0
        enc = subprocess.run([sys.executable, "-m", "geo_dmp_ros.tools.call_trigger", "/surface_encoder/encode",
                              "--timeout", "300"], env=env, capture_output=True, text=True, timeout=320)
        assert enc.returncode == 0, enc.stderr
        part = get_freeform_part("curved")
        a, b = part.point(0.65, -0.03), part.point(0.65, 0.03)
        g = sh(ROOT / "scripts/grind.sh", run, *a, *b, timeout=240)
        assert g.returncode == 0, g.stderr
        bag = Path(g.stdout.strip().splitlines()[-1])
        m, _ = grind_metrics(bag, "curved")
        assert m["lockstep"] is True, m
        assert m["contact_s"] > 1.5
        assert m["settle_clock"] == "simulation", m  # the clock was recorded
        # 3.3 s in contact, most of it the touch-down: the plan's force starts at its full 21.5 N,
        # the tool bounces once (a spike to ~18 N, contact lost, the ramp restarted) and the error
        # RMS over so short a pass came out 1.9-2.12 N in lockstep runs (the instant the stepper
        # starts is a service call, so the bounce differs a little). The force targets are
        # measured on the demo's grinds (README), not here.
        assert m["force_error_n"]["rms"] < 2.5, m
        assert m["position_error_mm"]["max"] < 1.5, m
        # (Stream rates depend on the machine's load: measured by geo-dmp bench nodes, not here.)
        assert m["orientation_error_deg"]["max"] < 4.0, m
    finally:
        down = sh(ROOT / "scripts/cell_down.sh", run, timeout=60)
        assert down.returncode == 0, down.stderr
        assert not list((run / "pids").glob("*.pid"))
