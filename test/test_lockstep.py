"""Lockstep: a grind's result does not depend on how busy the machine is.

Two fresh lockstep cells (each node its own process) reproduce the same demonstrated pass with
the 1 kHz stepper and the 125 Hz controller; during the second a busy loop holds one of the two
cores. Simulated time advances only when the controller has answered each cycle (and the
controller waits for the cycle's set-points and F/T readings), so the two grinds must give the
same force error RMS and orientation errors to 1 % (the force error's maximum, a spike at the
touch-down, to 8 %; position and lateral errors, tens of microns, to 0.02 and 0.01 mm).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cell_grind import DEMO, PY, REPRODUCE, ROOT, TOPICS, cell_env, sh, start_recording, stop_recording
from geo_dmp_ros.experiments.cell_report import grind_metrics

pytestmark = pytest.mark.cell

HOG = "import time\nend = time.time() + 600\nwhile time.time() < end:\n    pass\n"


def lockstep_grind(run: Path, domain: int) -> dict:
    """Bring up a lockstep cell in ``run`` on ``domain``, reproduce the demonstration, return the metrics."""
    up = sh(ROOT / "scripts/cell_up.sh", run, "--part", "curved", "--tool", "disc", "--domain", domain,
            "--record-topics", TOPICS, "--lockstep", timeout=240)
    try:
        assert up.returncode == 0, up.stderr
        assert "GEO_DMP_LOCKSTEP=1" in (run / "env.sh").read_text()
        started = sh(ROOT / "scripts/start_node.sh", run, "dmp_stepper", "-p", f"demo_bag:={DEMO}",
                     "-p", "tool_frame:=tool_disc_tcp")
        assert started.returncode == 0, started.stderr
        env = cell_env(domain, lockstep=True)
        assert sh(*PY, "geo_dmp_ros.tools.wait_for", "--quiet", "--timeout", "90", "--services", "/dmp_stepper/start",
                  env=env, timeout=120).returncode == 0
        bag = start_recording(env)
        grind = sh(*REPRODUCE, env=env, timeout=400)
        stop_recording(env)
        assert grind.returncode == 0, grind.stderr + grind.stdout
        log = (run / "logs" / "dmp_stepper.log").read_text()
        assert "geo pass complete" in log and " 0 missed periods" in log, log[-2000:]  # nothing is late in lockstep
    finally:
        down = sh(ROOT / "scripts/cell_down.sh", run, timeout=60)
        assert down.returncode == 0, down.stderr
    m, _ = grind_metrics(bag, "curved")
    assert m["lockstep"] is True and m["representative"] is True, m
    return m


@pytest.mark.skipif(not DEMO.is_dir(), reason="bags/curved_raster not shipped")
def test_two_lockstep_grinds_give_the_same_errors_one_of_them_beside_a_cpu_hog(tmp_path, ros_domain):
    quiet = lockstep_grind(tmp_path / "quiet", ros_domain)
    hog = subprocess.Popen([sys.executable, "-c", HOG])
    try:
        os.sched_setaffinity(hog.pid, {0})  # one of the two cores, fully busy
        ticks = os.sysconf("SC_CLK_TCK")
        end = time.monotonic() + 30.0
        while time.monotonic() < end:  # the hog is up and burning (0.3 s of CPU), not still starting
            with open(f"/proc/{hog.pid}/stat") as fh:
                if int(fh.read().rsplit(")", 1)[1].split()[11]) / ticks > 0.3:
                    break
            time.sleep(0.05)
        busy = lockstep_grind(tmp_path / "busy", ros_domain)
    finally:
        hog.kill()
        hog.wait(timeout=10)
    assert quiet["contact_s"] > 5.0, quiet
    # The force error RMS and the orientation errors to 1 % (floors for errors that are all but
    # zero). The instant the client starts the stepper after the approach is a service call, not a
    # cycle, so the touch-down differs a little: the force error's maximum, one spike there, agrees
    # to 8 % (seen: 2.7 and 3.9 % apart, 21.6 / 21.1 and 21.8 / 21.0 N), the position errors (tens
    # of microns) to 0.02 mm.
    for key, stat, rel, floor in (("force_error_n", "rms", 0.01, 0.01), ("force_error_n", "max", 0.08, 0.01),
                                  ("orientation_error_deg", "rms", 0.01, 0.01),
                                  ("orientation_error_deg", "max", 0.01, 0.01),
                                  ("position_error_mm", "rms", 0.01, 0.02), ("position_error_mm", "max", 0.01, 0.02)):
        a, b = quiet[key][stat], busy[key][stat]
        assert abs(a - b) <= max(rel * abs(a), floor), (key, stat, a, b)
    print({k: (quiet[k]["rms"], busy[k]["rms"], quiet[k]["max"], busy[k]["max"])
           for k in ("force_error_n", "orientation_error_deg")})
    a, b = quiet["path_deviation_mm"]["lateral"]["rms"], busy["path_deviation_mm"]["lateral"]["rms"]
    assert abs(a - b) <= max(0.01 * a, 0.01), (a, b)
    assert abs(quiet["contact_s"] - busy["contact_s"]) <= 0.01 * quiet["contact_s"]
