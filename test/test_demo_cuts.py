"""geo-dmp experiment demo-cuts: each method fitted to a demonstration cut later at its start.

Geo-DMP's phase is the path: cutting a few control cycles of the approach off the recording
leaves its skill where it was. The check runs on the shipped chamfer demonstration, offline."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.experiments.demo_cuts import cut, run_demo_cuts, spread
from geo_dmp_ros.io.bag_demo import read_demo_bag

ROOT = Path(__file__).resolve().parents[1]
EDGE = ROOT / "bags" / "chamfer" / "edge"

# Slow: fitting and rolling out a 20 s chamfer skill per cut takes tens of seconds in all.
pytestmark = [pytest.mark.skipif(not EDGE.is_dir(), reason="bags/chamfer/edge not shipped"), pytest.mark.slow]


@pytest.fixture(scope="module")
def edge():
    return read_demo_bag(EDGE)


def test_geo_does_not_move_with_the_cut_and_every_cut_is_reported(edge):
    results = run_demo_cuts(edge, starts=(0.0, 0.16), methods=("geo", "quat"))
    assert [(r.method, r.start_s) for r in results] == [("geo", 0.0), ("quat", 0.0), ("geo", 0.16), ("quat", 0.16)]
    geo = [r.ori_max_deg for r in results if r.method == "geo"]
    quat = [r.ori_max_deg for r in results if r.method == "quat"]
    print(f"max orientation error over the cuts: geo {geo}, quat {quat}")
    assert abs(geo[0] - geo[1]) < 0.1, geo
    assert all(np.isfinite(quat)) and min(quat) > 0.0
    s = spread(results)
    assert s["geo"]["cuts"] == 2 and s["geo"]["min"] <= s["geo"]["median"] <= s["geo"]["max"]


def test_cut_trims_and_restarts_time(edge):
    piece = cut(edge, 0.2, 0.1)
    assert piece.t[0] == 0.0
    assert piece.duration == pytest.approx(edge.duration - 0.3, abs=0.02)
    np.testing.assert_array_equal(piece.p[0], edge.p[np.searchsorted(edge.t, edge.t[0] + 0.2 - 1e-9)])


@pytest.mark.parametrize("kwargs, says", [
    ({"starts": (-0.1,)}, "must be >= 0"),
    ({"starts": (1e3,)}, "leaves 0 samples"),
    ({"starts": (0.0,), "methods": ("geo", "dmp")}, "unknown method"),
    ({"starts": (0.0,), "contact_n": 1e4}, "never presses"),
])
def test_bad_requests_say_what_is_wrong(edge, kwargs, says):
    with pytest.raises(ValueError, match=says):
        run_demo_cuts(edge, **kwargs)


def test_the_command_writes_json_and_refuses_bad_input(tmp_path):
    cmd = [str(Path(sys.executable).with_name("geo-dmp")), "experiment", "demo-cuts"]
    ok = subprocess.run(cmd + [str(EDGE), "--out", str(tmp_path), "--starts", "0.08", "--methods", "geo"],
                        capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    payload = json.loads((tmp_path / "demo_cuts.json").read_text())
    assert [c["start_s"] for c in payload["cuts"]] == [0.08] and set(payload["ori_max_deg"]) == {"geo"}
    assert "geo: max orientation error over 1 cuts" in ok.stdout
    bad = subprocess.run(cmd + [str(EDGE), "--out", str(tmp_path), "--starts", "0,x"], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and "--starts must be comma-separated seconds" in bad.stderr
    missing = subprocess.run(cmd + [str(tmp_path / "nope"), "--out", str(tmp_path)], capture_output=True,
                             text=True, timeout=120)
    assert missing.returncode == 2 and "no such bag" in missing.stderr


def test_the_report_summarizes_a_cuts_folder(tmp_path):
    from geo_dmp_ros.cli.main import CliError
    from geo_dmp_ros.cli.report_cmds import demo_cuts_lines

    payload = {"cuts": [{"start_s": 0.0, "end_s": 0.0}, {"start_s": 0.4, "end_s": 0.0}],
               "ori_max_deg": {"geo": {"cuts": 2, "min": 1.16, "median": 1.2, "max": 1.32},
                               "quat": {"cuts": 2, "min": 1.11, "median": 4.0, "max": 9.08}}}
    (tmp_path / "demo_cuts.json").write_text(json.dumps(payload))
    lines = demo_cuts_lines(tmp_path)
    assert lines == {
        "chamfer demonstration cut 0-0.4 s later (2 cuts), nominal max orientation error geo (deg)": "1.16-1.32, median 1.20",
        "chamfer demonstration cut 0-0.4 s later (2 cuts), nominal max orientation error quat (deg)": "1.11-9.08, median 4.00"}
    with pytest.raises(CliError, match="demo_cuts.json not found"):
        demo_cuts_lines(tmp_path / "elsewhere")


def test_workers_give_the_same_results_in_the_same_order(edge):
    serial = run_demo_cuts(edge, starts=(0.0, 0.16), methods=("geo",))
    parallel = run_demo_cuts(edge, starts=(0.0, 0.16), methods=("geo",), workers=2)
    assert parallel == serial
    with pytest.raises(ValueError, match="workers must be >= 1"):
        run_demo_cuts(edge, starts=(0.0,), workers=0)
