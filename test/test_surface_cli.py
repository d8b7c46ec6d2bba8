"""The surface commands of ``geo-dmp``: encode, plan (and its refusals), bench."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.cli.main import main
from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.core.craftsman import SURFACE_EXPERIMENT_STYLE, raster_demonstrations
from geo_dmp_ros.experiments.surface import pass_errors
from geo_dmp_ros.io.csv_io import read_demo_csv, write_demo_csv

PART = get_freeform_part("ridge")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("surface_cli")
    demos = raster_demonstrations(PART, np.random.default_rng(7),
                                   SURFACE_EXPERIMENT_STYLE.replace(repeats=1, rate=40.0))
    for k, demo in enumerate(demos):
        write_demo_csv(d / f"pass_{k:02d}.csv", demo)
    return d


@pytest.fixture(scope="module")
def model_file(workdir: Path) -> Path:
    out = workdir / "ridge.gsm"
    rc = main(["encode", *sorted(str(p) for p in workdir.glob("pass_*.csv")), "--out", str(out)])
    assert rc == 0 and out.is_file()
    return out


def _pt(x: float, y: float) -> list[str]:
    p = PART.point(PART.center[0] + x, PART.center[1] + y)
    return [f"{v:.6f}" for v in p]


def test_encode_prints_a_summary(workdir: Path, model_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = workdir / "again.gsm"
    assert main(["encode", *sorted(str(p) for p in workdir.glob("pass_*.csv")), "--out", str(out), "--method", "lwr",
                 "--orientation", "mean"]) == 0
    text = capsys.readouterr().out
    assert "14 passes" in text and "points" in text
    assert "support:" in text and "cm^2" in text
    assert "fit residuals: height rms" in text and "surface lwr" in text and "orientation mean" in text


def test_plan_writes_an_even_reference_at_the_feed_rate(workdir: Path, model_file: Path) -> None:
    ref_path = workdir / "ref.csv"
    rc = main(["plan", "--model", str(model_file), "--start", *_pt(-0.1, -0.1), "--goal", *_pt(0.1, 0.1),
               "--out", str(ref_path), "--step", "0.002"])
    assert rc == 0
    ref = read_demo_csv(ref_path)
    steps = np.linalg.norm(np.diff(ref.p, axis=0), axis=1)
    assert np.std(steps) / np.mean(steps) < 0.01
    assert ref.duration == pytest.approx(ref.path_length() / 0.02, rel=0.01)  # default feed 0.02 m/s
    # One demonstration per line at 40 Hz is noisier than the experiment's craftsman (two
    # repeats at 125 Hz): the orientation bound is looser here than the 3 degree target.
    err = pass_errors(PART, ref)
    assert np.max(np.abs(err.position)) < 1.5e-3 and np.max(err.orientation) < 5.0


def test_plan_raster_writes_numbered_passes(workdir: Path, model_file: Path) -> None:
    rc = main(["plan", "--model", str(model_file), "--start", *_pt(-0.1, 0.0), "--goal", *_pt(0.1, 0.0),
               "--out", str(workdir / "raster.csv"), "--raster", "0.04"])
    assert rc == 0
    files = sorted(workdir.glob("raster_*.csv"))
    assert 6 <= len(files) <= 8
    assert all(len(read_demo_csv(f)) > 10 for f in files)


@pytest.mark.parametrize(
    "start, goal, message",
    [
        ((0.0, 0.25), (0.0, 0.0), "start at .* outside the demonstrated region"),
        ((0.0, 0.0), (0.3, 0.0), "goal at .* outside the demonstrated region"),
    ],
)
def test_plan_refuses_points_off_the_part(model_file: Path, workdir: Path, capsys, start, goal, message) -> None:
    rc = main(["plan", "--model", str(model_file), "--start", *_pt(*start), "--goal", *_pt(*goal),
               "--out", str(workdir / "x.csv")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1
    import re

    assert re.search(message, err)


def test_plan_refuses_a_point_above_the_part(model_file: Path, workdir: Path, capsys) -> None:
    start = PART.point(PART.center[0], PART.center[1]) + [0.0, 0.0, 0.08]
    rc = main(["plan", "--model", str(model_file), "--start", *map(str, start), "--goal", *_pt(0.05, 0.05),
               "--out", str(workdir / "x.csv")])
    assert rc == 2 and "above the encoded surface" in capsys.readouterr().err


def test_plan_refuses_missing_and_corrupt_models(workdir: Path, model_file: Path, capsys) -> None:
    args = ["--start", *_pt(0.0, 0.0), "--goal", *_pt(0.05, 0.0), "--out", str(workdir / "x.csv")]
    assert main(["plan", "--model", str(workdir / "missing.gsm"), *args]) == 2
    assert "no such surface model file" in capsys.readouterr().err
    broken = workdir / "broken.gsm"
    broken.write_bytes(model_file.read_bytes()[:1000])
    assert main(["plan", "--model", str(broken), *args]) == 2
    assert "corrupt" in capsys.readouterr().err
    assert main(["plan", "--model", str(model_file), *args[:-2], "--out", str(workdir / "x.csv"), "--feed", "0"]) == 2
    assert "--feed must be > 0" in capsys.readouterr().err


def test_console_script_exit_status(workdir: Path, model_file: Path) -> None:
    """The installed `geo-dmp` entry point returns status 2 with a one-line reason."""
    exe = Path(sys.executable).with_name("geo-dmp")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "geo_dmp_ros.cli.main"]
    res = subprocess.run(cmd + ["plan", "--model", str(model_file), "--start", *_pt(0.0, 0.4), "--goal", *_pt(0.0, 0.0),
                                "--out", str(workdir / "y.csv")], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert res.returncode == 2
    assert res.stderr.strip().startswith("geo-dmp plan: error: start at")
    assert not (workdir / "y.csv").exists()


def test_encode_reads_bag_folders(workdir: Path, tmp_path: Path, capsys) -> None:
    from geo_dmp_ros.io.bag_demo import write_demo_bag

    bags = []
    for k, f in enumerate(sorted(workdir.glob("pass_*.csv"))):
        bag = tmp_path / f"bag_{k:02d}"
        write_demo_bag(bag, read_demo_csv(f))
        bags.append(str(bag))
    assert main(["encode", *bags, "--out", str(tmp_path / "from_bags.gsm")]) == 0
    assert "14 passes" in capsys.readouterr().out


def test_bench_writes_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench.json"
    assert main(["bench", "surface", "--sizes", "500", "1000", "2000", "--repeats", "1", "--plans", "2", "--quick",
                 "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [r["points"] for r in data["encode"]] == sorted(r["points"] for r in data["encode"])
    assert 400 < data["encode"][0]["points"] < 700
    assert data["plan"]["pass_length_m"] > 0.28 and data["plan"]["plan_ms_median"] > 0
    assert "plan of a" in capsys.readouterr().out
