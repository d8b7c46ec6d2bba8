"""The chamfer's quality: the pen's section removal model on synthetic poses whose answers follow
from geometry, and ``geo-dmp chamfer-quality`` on small bags."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.cli.main import main
from geo_dmp_ros.core import chamfer_section as cs
from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.demonstration import Demonstration
from geo_dmp_ros.core.parts import CHAMFER_PART
from geo_dmp_ros.io.bag_demo import write_demo_bag
from geo_dmp_ros.core.parts import CHAMFER_TILT_DEG

PART = CHAMFER_PART
PHIS = cs.station_angles()
DESIGN_W = np.sqrt(2.0) * PART.chamfer


def _near_stations(step: float = 2e-5, half: float = 1.2e-3) -> np.ndarray:
    """Angles of samples every ``step`` of arc within ``half`` of every station."""
    d = np.arange(-half, half + step / 2, step) / PART.radius
    return (PHIS[:, None] + d[None, :]).reshape(-1)


def _fits(depth: float = 0.0, tilt: float = cs.DESIGN_TILT_DEG, fn: float = 12.0):
    phi = _near_stations()
    p, z = cs.design_poses(phi, depth=depth, tilt_deg=tilt)
    sections = cs.cut_sections(p, z, np.full(len(phi), fn), PHIS)
    return [cs.fit_chamfer(s) for s in sections]


def test_the_cutter_matches_the_craftsman() -> None:
    assert cs.DESIGN_TILT_DEG == CHAMFER_TILT_DEG
    assert cs.PEN_BURR.half_angle_deg == pytest.approx(90.0 - abs(CHAMFER_TILT_DEG))
    assert cs.PEN_BURR.nose_radius == pytest.approx(0.003)
    assert len(PHIS) >= 10 and PHIS[0] > PART.phi_start and PHIS[-1] < PART.phi_end()
    with pytest.raises(ValueError, match="half_angle_deg"):
        cs.BurrCutter(half_angle_deg=90.0)


def test_design_pose_at_constant_depth_cuts_the_design_chamfer_everywhere() -> None:
    fits = _fits()
    assert all(f is not None for f in fits)
    for f in fits:
        assert f.angle_deg == pytest.approx(45.0, abs=1e-3)
        assert f.width == pytest.approx(DESIGN_W, abs=2e-6)
        assert f.depth == pytest.approx(PART.chamfer / np.sqrt(2.0), abs=2e-6)
        assert f.rms < 1e-6 and f.cutters > 50 and f.force == pytest.approx(12.0)


@pytest.mark.parametrize("dtilt", [5.0, -5.0])
def test_a_tilt_about_the_feed_turns_the_chamfer_by_as_much(dtilt: float) -> None:
    # The flank turns with the tool about the feed: leaning 5 deg less steepens the face by 5 deg.
    fits = _fits(tilt=cs.DESIGN_TILT_DEG + dtilt)
    for f in fits:
        assert f.angle_deg == pytest.approx(45.0 + dtilt, abs=1e-3)
        # The turned flank is still tangent to the ball, so it crosses the mid-face normal
        # r (1/cos - 1) deeper; from there it meets the top face (w = u) and the side (w = -u).
        m = np.tan(np.deg2rad(-dtilt))
        d = PART.chamfer / np.sqrt(2.0) + cs.PEN_BURR.nose_radius * (1 / np.cos(np.deg2rad(dtilt)) - 1)
        u1, u2 = -d / (1 - m), d / (1 + m)
        assert f.width == pytest.approx(np.hypot(u2 - u1, -u2 - u1), abs=2e-6)


def test_pressing_deeper_widens_the_chamfer_by_twice_the_depth() -> None:
    for d in (0.0001, 0.0003):
        for f in _fits(depth=d):
            assert f.angle_deg == pytest.approx(45.0, abs=1e-3)
            assert f.width == pytest.approx(DESIGN_W + 2 * d, abs=3e-6)


def test_samples_in_the_air_cut_nothing() -> None:
    phi = _near_stations()
    p, z = cs.design_poses(phi, depth=0.0002)
    sections = cs.cut_sections(p, z, np.full(len(phi), 1.0), PHIS)  # below the 3 N threshold
    assert all(s.cutters == 0 and not s.cut.any() for s in sections)
    assert all(cs.fit_chamfer(s) is None for s in sections)


# ----------------------------------------------------------------------------------------------
# The command on small bags
# ----------------------------------------------------------------------------------------------
def _grind(wobble_deg: float, depth_wobble: float) -> Demonstration:
    """The whole pass at 100 mm/s, 500 Hz, 12 N: the pen leaned by the design with a tilt wobble
    about the feed and a wobble of its depth."""
    length = PART.radius * (PART.sweep - np.deg2rad(6.0))
    t = np.arange(0.0, length / 0.1, 0.002)
    phi = PART.phi_start + np.deg2rad(3.0) + 0.1 * t / PART.radius
    k = (phi - phi[0]) / (phi[-1] - phi[0])
    tilt = cs.DESIGN_TILT_DEG + wobble_deg * np.sin(2 * np.pi * 5.3 * k)
    depth = depth_wobble * np.sin(2 * np.pi * 3.7 * k + 1.0)
    ps, qs = [], []
    for ph, ti, de in zip(phi, tilt, depth):
        p, _ = cs.design_poses([ph], depth=de, tilt_deg=ti)
        ps.append(p[0])
        qs.append(PART.design_orientation(ph, ti))
    return Demonstration.from_arrays(t, np.array(ps), quat.make_continuous(np.array(qs)), np.full(len(t), 12.0))


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("chamfer_bags")
    out = {"geo": root / "geo", "quat": root / "quat", "no_truth": root / "no_truth"}
    write_demo_bag(out["geo"], _grind(0.5, 0.00002), pose_topic="sim/tool_pose")
    quat_demo = _grind(4.0, 0.0001)
    write_demo_bag(out["quat"], quat_demo, pose_topic="sim/tool_pose")
    write_demo_bag(out["no_truth"], quat_demo)  # tool_pose, not the simulator's sim/tool_pose
    return out


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_chamfer_quality_command(bags: dict[str, Path], tmp_path: Path, capsys) -> None:
    out = tmp_path / "cq"
    rc, stdout, err = _run(["chamfer-quality", "--geo", str(bags["geo"]), "--quat", str(bags["quat"]),
                            "--out", str(out)], capsys)
    assert rc == 0, err
    assert "geo" in stdout and "quat" in stdout and "target:" in stdout
    result = json.loads((out / "chamfer_quality.json").read_text())
    assert result["model"]["stations"] == 12 and result["model"]["design_width_mm"] == pytest.approx(5.657, abs=1e-3)
    geo, qu = result["methods"]["geo"], result["methods"]["quat"]
    for b in (geo, qu):
        assert b["stations_cut"] == 12 and len(b["stations"]) == 12
        assert set(b["angle_deg"]) >= {"median", "iqr", "q25", "q75", "min", "max"}
        assert set(b["width_mm"]) >= {"median", "iqr", "min", "max"}
        assert all({"phi_deg", "angle_deg", "width_mm", "depth_mm", "force_n"} <= set(s) for s in b["stations"])
    assert geo["angle_deg"]["median"] == pytest.approx(45.0, abs=0.5)
    assert geo["angle_error_max_deg"] <= 0.6 and qu["angle_error_max_deg"] > 2.0
    assert geo["width_mm"]["median"] == pytest.approx(5.657, abs=0.05)
    assert geo["width_mm"]["iqr"] < 0.5 * qu["width_mm"]["iqr"]
    t = result["target"]
    assert t["met"] and t["geo_angle_within_tol"] and t["width_iqr_ok"]
    assert (out / "chamfer_box.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "chamfer_quality.md").read_text()
    assert "| geo | 12 |" in md and "| quat | 12 |" in md


def test_chamfer_quality_refuses_bad_input(bags: dict[str, Path], tmp_path: Path, capsys) -> None:
    rc, _, err = _run(["chamfer-quality", "--geo", str(bags["no_truth"]), "--quat", str(bags["quat"]),
                       "--out", str(tmp_path / "a")], capsys)
    assert rc == 2 and "no ground truth" in err and "/sim/tool_pose not in the bag" in err
    assert len(err.strip().splitlines()) == 1
    rc, _, err = _run(["chamfer-quality", "--geo", str(bags["geo"]), "--quat", str(bags["quat"]),
                       "--out", str(tmp_path / "b"), "--stations", "5"], capsys)
    assert rc == 2 and "--stations must be >= 10" in err
    rc, _, err = _run(["chamfer-quality", "--geo", str(tmp_path / "nope"), "--quat", str(bags["quat"]),
                       "--out", str(tmp_path / "c")], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
