"""``geo-dmp bag info / recover / export / import`` as a user runs them (the console script)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.core.demonstration import Demonstration
from geo_dmp_ros.io.bag_demo import write_demo_bag
from geo_dmp_ros.io.bag_reader import open_bag
from geo_dmp_ros.io.csv_io import read_demo_csv, write_demo_csv

GEO_DMP = str(Path(sys.executable).parent / "geo-dmp")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([GEO_DMP, *args], capture_output=True, text=True, timeout=120)


def _demo(n: int = 60) -> Demonstration:
    t = np.arange(n) * 0.008
    p = np.column_stack([0.5 + 0.1 * t, 0.01 * np.sin(t), np.full(n, 0.3)])
    q = np.tile([0.0, 1.0, 0.0, 0.0], (n, 1))
    return Demonstration.from_arrays(t, p, q, 12 + np.cos(t))


@pytest.mark.slow
def test_import_info_export_round_trip(tmp_path: Path) -> None:
    demo = _demo()
    write_demo_csv(tmp_path / "in.csv", demo)
    r = _run("bag", "import", str(tmp_path / "in.csv"), "--out", str(tmp_path / "b"), "--wrench-rate", "1000")
    assert r.returncode == 0, r.stderr
    r = _run("bag", "info", str(tmp_path / "b"), "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["topics"]["/tool_pose"] == {"type": "geometry_msgs/msg/PoseStamped", "count": 60}
    assert info["topics"]["/ft_sensor/wrench"]["count"] == 473  # 0.472 s at 1 kHz, both ends
    table = _run("bag", "info", str(tmp_path / "b"))
    assert table.returncode == 0 and "/ft_sensor/wrench" in table.stdout and "geometry_msgs/msg/WrenchStamped" in table.stdout
    r = _run("bag", "export", str(tmp_path / "b"), "--out", str(tmp_path / "out.csv"))
    assert r.returncode == 0, r.stderr
    back = read_demo_csv(tmp_path / "out.csv")
    np.testing.assert_allclose(back.p, demo.p, atol=1e-8)
    np.testing.assert_allclose(back.fn, demo.fn, atol=1e-6)


@pytest.mark.slow
def test_recover_and_errors(tmp_path: Path) -> None:
    write_demo_bag(tmp_path / "full", _demo(400))
    killed = tmp_path / "killed"
    killed.mkdir()
    data = (tmp_path / "full" / "full_0.mcap").read_bytes()
    (killed / "killed_0.mcap").write_bytes(data[: len(data) - 300])  # summary and footer gone

    r = _run("bag", "info", str(killed))
    assert r.returncode == 2
    assert "no metadata.yaml" in r.stderr and "geo-dmp bag recover" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1  # one clear line, no traceback

    r = _run("bag", "recover", str(killed))
    assert r.returncode == 0, r.stderr
    assert "recovered 800 messages" in r.stdout
    assert open_bag(tmp_path / "killed_recovered").message_count == 800
    r = _run("bag", "recover", str(tmp_path / "full"))
    assert r.returncode == 2 and "nothing to recover" in r.stderr

    r = _run("bag", "export", str(tmp_path / "full"), "--out", str(tmp_path / "x.csv"), "--wrench-topic", "wrench")
    assert r.returncode == 2 and "no topic /wrench" in r.stderr
    assert not (tmp_path / "x.csv").exists()
    r = _run("bag", "info", str(tmp_path / "absent"))
    assert r.returncode == 2 and "no such bag" in r.stderr


@pytest.mark.cell
def test_bench_recorder_smoke(tmp_path: Path, ros_domain: int) -> None:
    """A 2 s run of `geo-dmp bench recorder` (the 60 s / 600 s runs are measurements, not tests)."""
    report = tmp_path / "r.json"
    r = subprocess.run([GEO_DMP, "bench", "recorder", "--duration", "2", "--domain", str(ros_domain),
                        "--reliability", "reliable", "--work", str(tmp_path / "work"), "--out", str(report)],
                       capture_output=True, text=True, timeout=180)
    # Exit 1 means drops were measured: that is a result (it depends on the machine's load,
    # see the recorder tests for the drop-free assertion), not a broken bench.
    assert r.returncode in (0, 1), r.stdout + r.stderr
    result = json.loads(report.read_text())
    assert [row["published"] for row in result["topics"]] == [2000, 2000, 2000]
    assert all(row["recorded"] + row["dropped"] == 2000 and row["recorded"] > 0 for row in result["topics"])
    assert result["dropped_total"] == sum(g["missing"] for g in result["gaps"])  # every loss located
    assert result["exit_code"] == 0  # SIGINT closed the bag
    assert open_bag(result["bag"]).message_count == sum(row["recorded"] for row in result["topics"])
    assert (r.returncode == 0) == (result["dropped_total"] == 0)
