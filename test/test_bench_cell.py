"""``geo-dmp bench cell`` as a user runs it: one chamfer pass of the ``new`` variant in a cell of
its own (on the test's ``ros_domain``). A smoke test: every metric is there and finite, the pass
completed, the recorder's completeness was computed, every process the bench started is gone. No
load-dependent threshold (those are the bench's targets, read from its table). The cell runs in
lockstep (--lockstep), so that the pass completes however busy the machine is: in real time,
beside a CPU hog, this VM's 60-150 ms stalls tripped the controller's set-point watchdog."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from geo_dmp_ros.bench.cell import METRICS, NODES

pytestmark = pytest.mark.cell

ROOT = Path(__file__).resolve().parents[1]
GEO_DMP = str(Path(sys.executable).parent / "geo-dmp")


def _running(pid: int, name: str) -> bool:
    """Process ``pid`` exists and is still ``name`` (not a reused PID)."""
    try:
        return name.encode() in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


@pytest.mark.skipif(not (ROOT / "bags" / "chamfer" / "edge").is_dir(), reason="bags/chamfer/edge not shipped")
def test_bench_cell_smoke(tmp_path: Path, ros_domain: int) -> None:
    out = tmp_path / "bench_cell.json"
    work = tmp_path / "work"
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    # The demonstration's pace (the pass 23 s, the bench 35 s on a quiet machine; at half pace, which
    # an older controller needed to get past the demonstration's force dip, 60 s and 110 s in the suite).
    r = subprocess.run([GEO_DMP, "bench", "cell", "--variants", "new", "--domains", str(ros_domain), "--speed", "1.0",
                        "--lockstep", "--out", str(out), "--work", str(work)],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "passes completed" in r.stdout and "CPU the four nodes (cores)" in r.stdout
    res = json.loads(out.read_text())
    assert res["config"]["variants"] == ["new"] and res["config"]["domains"] == [ros_domain]
    assert res["config"]["lockstep"] is True
    summary = res["summary"]["new"]
    assert summary["runs"] == summary["completed"] == 1
    run = res["runs"][0]
    assert run["completed"] and not run["failure"], run["failure"]
    for m in METRICS:
        value = run["metrics"].get(m.key)
        assert isinstance(value, (int, float)) and math.isfinite(value), (m.key, value)
        assert summary["metrics"][m.key]["n"] == 1
    assert set(run["exit_codes"]) == {*NODES, "subscriber"}
    # The pass: what the stepper published and what the recorder kept of it.
    details = run["details"]
    assert details["stepper_final_status"].startswith("done: pass 1:")
    assert run["metrics"]["setpoints"] > 1000 and run["metrics"]["pass_s"] > 1.0
    recorder = details["recorder"]
    assert recorder["published"] == run["metrics"]["setpoints"] + 5  # plus the final zero-force set-points
    assert 0 < recorder["desired_pose_in_bag_after_start"] <= recorder["published"]
    assert 0 < run["metrics"]["recorder_completeness_pct"] <= 100.0
    assert Path(recorder["bag"]).is_dir()
    assert all(run["metrics"][f"cpu_{n}"] > 0 for n in NODES)
    assert set(res["checks"]["new"]) >= {"passes_completed", "cpu_nodes_sum", "real_time_factor"}
    # Every process the bench started has ended.
    assert set(details["pids"]) == {*NODES, "subscriber"}
    name_in_cmdline = {"subscriber": "cell_subscriber"}
    assert not [n for n, pid in details["pids"].items() if _running(pid, name_in_cmdline.get(n, n))]
    for name in (*NODES, "subscriber"):
        assert (work / "new_1" / "logs" / f"{name}.log").is_file()
