"""The geo-dmp reproduce contract, run as a real console script."""
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.io.csv_io import read_demo_csv, write_demo_csv

GEO_DMP = str(Path(sys.executable).with_name("geo-dmp"))


@pytest.fixture(scope="module")
def demo_csv(tmp_path_factory, chamfer_short):
    path = tmp_path_factory.mktemp("cli") / "demo.csv"
    write_demo_csv(path, chamfer_short[0])
    return path


def run(*args):
    return subprocess.run([GEO_DMP, *map(str, args)], capture_output=True, text=True, timeout=300)


def test_reproduce_writes_1khz_setpoints_in_the_csv_columns(demo_csv, tmp_path, chamfer_short):
    out = tmp_path / "geo.csv"
    res = run("reproduce", demo_csv, "--method", "geo", "--out", out, "--speed", "2", "--hold", "1.0", "0.5")
    assert res.returncode == 0, res.stderr
    with out.open() as fh:
        assert next(csv.reader(fh)) == ["t", "x", "y", "z", "qw", "qx", "qy", "qz", "fn"]
    sp = read_demo_csv(out)
    assert np.allclose(np.diff(sp.t), 0.001)
    # Twice as fast plus the half-second hold.
    nominal = chamfer_short[0].duration
    assert 0.5 * nominal - 1.0 < sp.duration < 0.5 * nominal + 1.0


def test_reproduce_goal_and_basis_options(demo_csv, tmp_path, chamfer_short):
    out = tmp_path / "riem.csv"
    g = chamfer_short[0]
    goal = list(g.p[-1] + [0, 0, 0.002]) + list(g.q[-1])
    res = run("reproduce", demo_csv, "--method", "riemannian", "--n-basis", "30", "--out", out, "--goal", *goal)
    assert res.returncode == 0, res.stderr
    assert np.linalg.norm(read_demo_csv(out).p[-1] - np.asarray(goal[:3])) < 1e-3


@pytest.mark.parametrize(
    "content,reason",
    [
        ("t,x,y,z,qw,qx,qy\n0,0,0,0,1,0,0\n", "missing column"),
        ("t,x,y,z,qw,qx,qy,qz,fn\n0,0,0,0,1,0,0,0,0\n1,0,0,0,1,0,0,0,0\n", "too few samples"),
        ("t,x,y,z,qw,qx,qy,qz,fn\n" + "".join(f"{i},{i},0,0,2,0,0,0,0\n" for i in range(5)), "not a unit quaternion"),
        ("t,x,y,z,qw,qx,qy,qz,fn\n" + "".join(f"{i},nan,0,0,1,0,0,0,0\n" for i in range(5)), "NaN"),
        ("t,x,y,z,qw,qx,qy,qz,fn\n" + "".join(f"{-i},{i},0,0,1,0,0,0,0\n" for i in range(5)), "not strictly increasing"),
        ("t,x,y,z,qw,qx,qy,qz,fn\n0,a,0,0,1,0,0,0,0\n", "expected numbers"),
    ],
)
def test_bad_input_gives_one_line_reason_and_nonzero_exit(tmp_path, content, reason):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    res = run("reproduce", bad, "--out", tmp_path / "o.csv")
    assert res.returncode != 0
    assert reason in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.slow
def test_missing_file_and_bad_options(tmp_path, demo_csv):
    res = run("reproduce", tmp_path / "nope.csv", "--out", tmp_path / "o.csv")
    assert res.returncode != 0 and "no such file" in res.stderr
    res = run("reproduce", demo_csv, "--out", tmp_path / "o.csv", "--speed", "0")
    assert res.returncode != 0 and "--speed" in res.stderr
