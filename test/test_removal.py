"""Material removal by Preston's law (core/removal.py, experiments/removal.py, ``geo-dmp removal``):
numbers that follow from the physics (a stationary tool's centre depth, the removed volume
whatever the footprint, a layer spilling into the next, the calibrated pass over the thick paint),
the command on real MCAP bags written with the project's writer, and its errors on bad input."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.cli.main import main
from geo_dmp_ros.core import removal as rm
from geo_dmp_ros.core.coating import Coating
from geo_dmp_ros.core.demonstration import Demonstration
from geo_dmp_ros.core.parts import FreeFormPart, get_freeform_part
from geo_dmp_ros.experiments.removal import layer_stats
from geo_dmp_ros.io.bag_demo import write_demo_bag
from geo_dmp_ros.io.csv_io import write_demo_csv

KP = rm.KP_DEFAULT
#: A small disc (5 mm patch at 20 N) for the physics identities, on maps a few centimetres wide.
DISC5 = rm.ToolFootprint("disc5", 0.005, 20.0, 1.0 / 3.0, 0.020, 10000.0, 0.0025)
DOWN_Q = (0.0, 1.0, 0.0, 0.0)  # wxyz: half a turn about x, the tool's z axis along world -z
DOWN = (0.0, 0.0, -1.0)


def _zeros(x, y):
    return np.zeros(np.broadcast(x, y).shape)


def _flat(paint_mm: float = 2.0, putty_mm: float = 2.5, half: float = 0.03) -> FreeFormPart:
    """A flat square part at z = 0 under a uniform coating."""
    return FreeFormPart("flat", (0.0, 0.0, 0.0), (half, half), _zeros, _zeros, "flat test part",
                        Coating.from_spec(f"uniform:{paint_mm}", putty_mm))


def _hold(hmap: rm.HeightMap, fp: rm.ToolFootprint, point, force: float, T: float, axis=DOWN) -> rm.RemovalRun:
    """The tool held still at ``point`` pressing ``force`` for ``T`` seconds."""
    p = np.array([point, point], float)
    return rm.preston_removal(hmap, fp, [0.0, T], p, [axis, axis], [force, force], KP)


def _centre(hmap: rm.HeightMap, i: int, j: int) -> np.ndarray:
    return np.array([hmap.x[i], hmap.y[j], 0.0])


def test_stationary_tool_removes_kp_p0_v_T_at_its_centre() -> None:
    T, F = 0.05, 20.0
    hertz = rm.HeightMap.from_part(_flat(), cell=0.00025)
    _hold(hertz, DISC5, _centre(hertz, 100, 110), F, T)
    p0 = 3 * F / (2 * np.pi * DISC5.patch_radius**2)  # a = 5 mm at the reference 20 N
    assert DISC5.peak_pressure(F) == pytest.approx(p0)
    assert hertz.removed[110, 100] == pytest.approx(KP * p0 * DISC5.speed * T, rel=0.01)
    assert hertz.removed[110, 100] == pytest.approx(hertz.removed.max())
    uniform = rm.HeightMap.from_part(_flat(), cell=0.00025)
    flat_pad = rm.ToolFootprint("pad", 0.005, 20.0, 1 / 3, 0.02, 10000.0, 0.0025, "uniform")
    _hold(uniform, flat_pad, _centre(uniform, 100, 110), F, T)
    assert uniform.removed[110, 100] == pytest.approx(KP * F / (np.pi * 0.005**2) * flat_pad.speed * T, rel=0.01)
    # Hertz's peak is 3/2 of the mean pressure; the patch's edge (5 mm out) is not cut.
    assert hertz.removed[110, 100] / uniform.removed[110, 100] == pytest.approx(1.5, rel=0.01)
    assert hertz.removed[110, 100 + 21] == 0.0 and uniform.removed[110, 100 + 21] == 0.0
    # Half the force: Hertz's patch shrinks as F^(1/3), so the peak falls only as F^(1/3).
    half = rm.HeightMap.from_part(_flat(), cell=0.00025)
    _hold(half, DISC5, _centre(half, 100, 110), F / 2, T)
    assert half.removed[110, 100] / hertz.removed[110, 100] == pytest.approx(0.5 ** (1 / 3), rel=0.01)


@pytest.mark.parametrize("footprint", [
    rm.DISC,
    rm.ToolFootprint("flat pad", 0.005, 20.0, 0.0, 0.02, 10000.0, 0.0025, "uniform"),
    rm.ToolFootprint("wide", 0.012, 20.0, 0.0, 0.02, 10000.0, 0.0025),
    rm.ToolFootprint("below a cell", 0.0001, 12.0, 1 / 3, 0.003, 25000.0, 0.003),
], ids=lambda f: f.name)
def test_removed_volume_is_kp_v_F_T_whatever_the_footprint(footprint: rm.ToolFootprint) -> None:
    T, F = 0.2, 15.0
    flat = rm.HeightMap.from_part(_flat(), cell=0.0005)
    run = _hold(flat, footprint, (0.001, -0.002, 0.0), F, T)
    expected = KP * footprint.speed * F * T
    assert run.impulse == pytest.approx(F * T)
    assert run.volume == pytest.approx(expected, rel=1e-9)
    assert flat.removed_volume() == pytest.approx(expected, rel=1e-9)
    # On the coated dome's 20-degree slope, the tool along the inward normal: the cells' surface
    # areas carry the same volume.
    part = get_freeform_part("coated")
    dome = rm.HeightMap.from_part(part, cell=0.0005)
    x, y = part.center[0] + 0.06, part.center[1] + 0.02
    slope = np.degrees(np.arccos(part.normal(x, y)[2]))
    assert 15 < slope < 30
    run = _hold(dome, footprint, part.point(x, y), F, T, axis=-part.normal(x, y))
    assert dome.removed_volume() == pytest.approx(expected, rel=1e-9)
    # The map's plan area of the patch is smaller than its surface area there.
    if footprint.patch_radius > 0.004:
        cut = dome.removed > 0
        assert np.sum(dome.area[cut]) > 1.03 * dome.cell**2 * np.count_nonzero(cut)


def test_a_layer_spills_into_the_next_and_then_into_the_part() -> None:
    flat = rm.HeightMap.from_part(_flat(paint_mm=1.0, putty_mm=1.0), cell=0.0005)
    i = j = 60
    centre_rate = KP * DISC5.peak_pressure(20.0) * DISC5.speed
    _hold(flat, DISC5, _centre(flat, i, j), 20.0, 0.0025 / centre_rate)  # ~2.5 mm at the centre
    total = flat.removed[j, i]
    assert total == pytest.approx(0.0025, rel=0.01)
    depth, left = flat.depth_per_layer(), flat.remaining()
    assert np.allclose(depth.sum(axis=-1), flat.removed)
    assert depth[j, i, 0] == pytest.approx(0.001) and depth[j, i, 1] == pytest.approx(0.001)  # paint, putty gone
    assert depth[j, i, 2] == pytest.approx(total - 0.002)  # the rest into the part
    assert left[j, i, 0] == 0.0 and left[j, i, 1] == 0.0
    # Further out only the paint was cut into: Hertz's depth falls as sqrt(1 - r^2/a^2).
    k = i + 9  # 4.5 mm out: sqrt(1 - 0.81) = 0.44 of the centre's depth, 1.09 mm
    assert flat.removed[j, k] == pytest.approx(total * np.sqrt(1 - 0.81), rel=0.02)
    assert left[j, k, 0] == 0.0 and 0 < depth[j, k, 1] < 0.0002 and depth[j, k, 2] == 0.0
    stats = layer_stats(flat)
    assert stats["paint"]["max_depth_mm"] == pytest.approx(1.0)
    assert stats["putty"]["max_depth_mm"] == pytest.approx(1.0)
    assert stats["part"]["max_depth_mm"] == pytest.approx((total - 0.002) * 1e3)
    # Where the paint is gone the putty is exposed, unless it is gone too (the part is).
    assert stats["paint"]["removed_fraction"] == pytest.approx(
        stats["putty"]["exposed_fraction"] + stats["part"]["exposed_fraction"])
    assert stats["part"]["exposed_fraction"] > 0


def _line(part: FreeFormPart, start, end, feed: float, force: float, rate: float = 125.0, air: float = 0.0):
    """A straight pass on ``part``'s surface at ``feed`` (m/s) pressing ``force`` (N), the tool
    along the inward normal; ``air`` seconds hovering 5 mm above either end first and last."""
    a, b = np.asarray(start, float), np.asarray(end, float)
    length = np.linalg.norm(b - a)
    s = np.linspace(0.0, 1.0, int(round(length / feed * rate)) + 1)
    xy = a + s[:, None] * (b - a)
    p = part.point(xy[:, 0], xy[:, 1])
    n = part.normal(xy[:, 0], xy[:, 1])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    t = arc / feed
    fn = np.full(len(t), force)
    if air > 0:
        k = int(round(air * rate))
        t = np.concatenate([t[0] - air + np.arange(k) / rate, t, t[-1] + (1 + np.arange(k)) / rate])
        p = np.concatenate([np.repeat(p[:1] + 0.005 * n[:1], k, 0), p, np.repeat(p[-1:] + 0.005 * n[-1:], k, 0)])
        n = np.concatenate([np.repeat(n[:1], k, 0), n, np.repeat(n[-1:], k, 0)])
        fn = np.concatenate([np.zeros(k), fn, np.zeros(k)])
    return t - t[0], p, -n, fn


def test_calibrated_kp_takes_the_thick_paint_off_in_the_craftsman_pass() -> None:
    # The calibration's own numbers: 20 N over 2 mm of paint at his 22 mm/s mean feed.
    fp = rm.DISC
    assert rm.KP_DEFAULT == pytest.approx(4 * fp.patch_radius * 0.022 * 0.002 / (3 * 20.0 * fp.speed))
    flat = rm.HeightMap.from_part(_flat(paint_mm=2.0), cell=0.0005)
    t, p, axis, fn = _line(flat.part, (-0.02, 0.0), (0.02, 0.0), rm.CRAFTSMAN_FEED, rm.CRAFTSMAN_FORCE)
    run = rm.preston_removal(flat, fp, t, p, axis, fn, KP)
    assert run.contact_time == pytest.approx(0.04 / rm.CRAFTSMAN_FEED, rel=1e-6)
    col = flat.removed[:, len(flat.x) // 2]
    y = flat.y
    # Across the track the depth is the line integral of the Hertz patch: 2 mm (1 - y^2/a^2).
    a = fp.patch_radius
    assert col.max() == pytest.approx(0.002 * (1 - (0.00025 / a) ** 2), rel=0.005)
    half_a = np.argmin(np.abs(y - 0.5 * a))
    assert col[half_a] == pytest.approx(0.002 * (1 - (y[half_a] / a) ** 2), rel=0.02)
    assert layer_stats(flat)["putty"]["max_depth_mm"] < 0.005  # the putty is reached, not cut
    # A second pass takes as much again, all of it from the putty on the centre line.
    rm.preston_removal(flat, fp, t, p, axis, fn, KP)
    assert layer_stats(flat)["putty"]["max_depth_mm"] == pytest.approx(2.0, rel=0.01)

    # The same pass on the coated dome, over its thick half: about 2 mm, and the putty intact.
    part = get_freeform_part("coated")
    cx, cy = part.center[:2]
    lines = [((cx - 0.03, cy + 0.07), (cx + 0.03, cy + 0.07)), ((cx - 0.07, cy - 0.03), (cx - 0.07, cy + 0.03))]
    start, end = next(ln for ln in lines if np.all(part.coating.paint_at(
        np.linspace(ln[0][0], ln[1][0], 50) - cx, np.linspace(ln[0][1], ln[1][1], 50) - cy) > 0.00199))
    dome = rm.HeightMap.from_part(part, cell=0.0005)
    run = rm.preston_removal(dome, fp, *_line(part, start, end, rm.CRAFTSMAN_FEED, rm.CRAFTSMAN_FORCE), KP)
    stats = layer_stats(dome)
    assert stats["paint"]["max_depth_mm"] == pytest.approx(2.0, abs=0.01)  # the paint reached through
    assert stats["putty"]["max_depth_mm"] < 0.1
    assert 0.0 < stats["paint"]["removed_fraction"] < 0.01


def test_contact_threshold_and_quaternion_orientation() -> None:
    flat = rm.HeightMap.from_part(_flat(), cell=0.0005)
    t, p, axis, _ = _line(flat.part, (-0.01, 0.0), (0.01, 0.0), 0.02, 20.0)
    run = rm.preston_removal(flat, rm.DISC, t, p, axis, np.full(len(t), 2.9), KP, contact_n=3.0)
    assert run.contact_time == 0.0 and flat.removed.max() == 0.0
    by_axis = rm.HeightMap.from_part(_flat(), cell=0.0005)
    by_quat = rm.HeightMap.from_part(_flat(), cell=0.0005)
    fn = np.where(np.arange(len(t)) % 7 == 0, 1.0, 20.0)  # every 7th sample lifts off
    r1 = rm.preston_removal(by_axis, rm.DISC, t, p, axis, fn, KP)
    r2 = rm.preston_removal(by_quat, rm.DISC, t, p, np.tile(DOWN_Q, (len(t), 1)), fn, KP)
    assert np.allclose(by_axis.removed, by_quat.removed)
    # Intervals touching a lifted sample do not grind: 2 of every 7.
    assert r1.contact_time == pytest.approx(r2.contact_time)
    assert r1.contact_time == pytest.approx(t[-1] * 5 / 7, rel=0.05)
    with pytest.raises(ValueError, match="orientation"):
        rm.preston_removal(by_axis, rm.DISC, t, p, np.zeros((len(t), 2)), fn, KP)
    with pytest.raises(ValueError, match="backwards"):
        rm.preston_removal(by_axis, rm.DISC, t[::-1], p, axis, fn, KP)


def test_calibration_follows_the_craftsman() -> None:
    """The constants k_p rests on are the simulated craftsman's and the coating's."""
    from geo_dmp_ros.core.craftsman import CELL_STYLE, raster_lines

    part = get_freeform_part("coated")
    assert rm.CRAFTSMAN_FEED == pytest.approx(np.mean(CELL_STYLE.feed_speed))
    assert float(np.max(part.coating.paint_at(np.linspace(-0.1, 0.1, 41), np.linspace(-0.1, 0.1, 41)))) == pytest.approx(
        rm.CRAFTSMAN_PAINT)
    thick = np.array([[-0.1, 0.1], [0.1, 0.1], [0.1, -0.1], [-0.1, -0.1]])
    thick = thick[np.argmax(part.coating.paint_at(thick[:, 0], thick[:, 1]))]
    assert part.coating.craftsman_force(*thick) == pytest.approx(rm.CRAFTSMAN_FORCE)
    # One pass over any point: his default raster (5 lines) is further apart than the disc's track.
    lines = raster_lines(part, 5)
    across = np.abs(np.diff(lines[:, 0, :], axis=0)).max(axis=1)
    assert np.all(across > 2 * rm.DISC.radius(25.0))
    assert rm.CRAFTSMAN_PASSES == 1


# ----------------------------------------------------------------------------------- the command

def _pass_demo(part: FreeFormPart, force: float = rm.CRAFTSMAN_FORCE) -> Demonstration:
    """A straight synthetic pass over the coated part's thick half, with hovering before and after."""
    cx, cy = part.center[:2]
    lines = [((cx - 0.04, cy + 0.07), (cx + 0.04, cy + 0.07)), ((cx - 0.07, cy - 0.04), (cx - 0.07, cy + 0.04))]
    start, end = next(ln for ln in lines if part.coating.paint_at(ln[0][0] - cx, ln[0][1] - cy) > 0.00199
                      and part.coating.paint_at(ln[1][0] - cx, ln[1][1] - cy) > 0.00199)
    t, p, axis, fn = _line(part, start, end, rm.CRAFTSMAN_FEED, force, air=0.3)
    from geo_dmp_ros.core import quaternion as quat

    q = quat.frame_from_z_and_x(axis, np.tile([1.0, 0.0, 0.0], (len(t), 1)))
    return Demonstration.from_arrays(t, p, quat.make_continuous(q), fn)


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_removal_command_on_an_execution_bag_and_its_plan(tmp_path: Path, capsys) -> None:
    part = get_freeform_part("coated")
    demo = _pass_demo(part)
    bag = tmp_path / "grind"
    write_demo_bag(bag, demo, pose_topic="sim/tool_pose", wrench_rate=1000.0)
    rc, out, err = _run(["removal", str(bag), "--part", "coated", "--out", str(tmp_path / "exec")], capsys)
    assert rc == 0, err
    assert "paint removed" in out and "max depth into the putty" in out
    result = json.loads((tmp_path / "exec" / "removal.json").read_text())
    assert result["sources"] == ["ground_truth"] and result["part"] == "coated"
    assert result["model"]["kp_per_pa"] == pytest.approx(rm.KP_DEFAULT)
    item = result["inputs"][0]
    assert item["contact_s"] == pytest.approx(demo.t[-1] - 0.6, abs=0.02)  # the hovering is not ground
    assert item["removed_mm3"] == pytest.approx(
        1e9 * rm.KP_DEFAULT * rm.DISC.speed * rm.CRAFTSMAN_FORCE * item["contact_s"], rel=0.01)
    paint, putty = result["layers"]["paint"], result["layers"]["putty"]
    assert paint["max_depth_mm"] == pytest.approx(2.0, abs=0.01)
    assert result["max_putty_depth_mm"] < 0.1 and result["max_part_depth_mm"] == 0.0
    assert 0 < result["paint_removed_fraction"] < 0.01
    assert result["putty_exposed_fraction"] == pytest.approx(result["paint_removed_fraction"])
    assert 0 < result["touched_fraction"] < 0.05 and putty["initial_max_mm"] == pytest.approx(2.5)
    thick, thin = result["by_paint_mm"]["2.0"], result["by_paint_mm"]["1.0"]
    assert thin["touched_fraction"] == 0.0 and thick["touched_fraction"] > 0
    assert 0 < thick["paint_removed_fraction_of_touched"] < 0.5 and thick["max_putty_depth_mm"] < 0.1
    for name in ("paint_before", "paint_after", "putty_depth"):
        png = tmp_path / "exec" / result["maps"][name]
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # The same pass as a planned reference, tracked perfectly: the same removal; a higher k_p
    # cuts into the putty.
    csv = tmp_path / "pass.csv"
    write_demo_csv(csv, demo)
    rc, _, err = _run(["removal", "--planned", str(csv), "--part", "coated", "--out", str(tmp_path / "plan"),
                       "--kp", str(2 * rm.KP_DEFAULT), "--cell", "1"], capsys)
    assert rc == 0, err
    plan = json.loads((tmp_path / "plan" / "removal.json").read_text())
    assert plan["sources"] == ["planned"] and plan["model"]["cell_mm"] == pytest.approx(1.0)
    assert plan["inputs"][0]["removed_mm3"] == pytest.approx(2 * item["removed_mm3"], rel=0.01)
    assert plan["max_putty_depth_mm"] == pytest.approx(2.0, rel=0.05)


def test_removal_command_refuses_bad_input(tmp_path: Path, capsys) -> None:
    part = get_freeform_part("coated")
    demo = _pass_demo(part)
    no_truth = tmp_path / "no_truth"
    write_demo_bag(no_truth, demo)  # tool_pose, not the simulator's sim/tool_pose
    rc, _, err = _run(["removal", str(no_truth), "--out", str(tmp_path / "a")], capsys)
    assert rc == 2 and "no ground truth" in err and "/sim/tool_pose not in the bag" in err
    assert len(err.strip().splitlines()) == 1

    bag = tmp_path / "grind"
    write_demo_bag(bag, demo, pose_topic="sim/tool_pose")
    rc, _, err = _run(["removal", str(bag), "--part", "curved", "--out", str(tmp_path / "b")], capsys)
    assert rc == 2 and "part 'curved' has no layers; use 'coated'" in err
    rc, _, err = _run(["removal", str(bag), "--part", "nope", "--out", str(tmp_path / "c")], capsys)
    assert rc == 2 and "unknown part 'nope'" in err

    air = tmp_path / "air"
    write_demo_bag(air, Demonstration.from_arrays(demo.t, demo.p, demo.q, np.full(len(demo.t), 1.0)),
                   pose_topic="sim/tool_pose")
    rc, _, err = _run(["removal", str(air), "--out", str(tmp_path / "d")], capsys)
    assert rc == 2 and "no contact" in err and "largest normal force 1.00 N" in err
    rc, _, err = _run(["removal", str(bag), "--setpoints", "--out", str(tmp_path / "e")], capsys)
    assert rc == 2 and "no set-points" in err
    rc, _, err = _run(["removal", "--out", str(tmp_path / "f")], capsys)
    assert rc == 2 and "nothing to grind" in err
    assert not any((tmp_path / d).exists() for d in "abcdef")


def test_region_stats_count_inside_the_region_only() -> None:
    from geo_dmp_ros.experiments.removal import region_stats

    flat = rm.HeightMap.from_part(_flat(paint_mm=1.0, putty_mm=1.0), cell=0.0005)
    i = j = 60
    centre_rate = KP * DISC5.peak_pressure(20.0) * DISC5.speed
    _hold(flat, DISC5, _centre(flat, i, j), 20.0, 0.0015 / centre_rate)  # 1.5 mm at the centre
    gone = flat.removed >= 0.001 - rm.GONE_TOL
    assert gone.any() and not gone.all()
    # The region is where the paint went, plus as much again where it did not: half is removed.
    region = gone.copy()
    rest = np.flatnonzero(~gone.ravel())[: int(gone.sum())]
    region.ravel()[rest] = True
    area = flat.area
    stats = region_stats(flat, region)
    assert stats["paint_removed_fraction"] == pytest.approx(area[gone].sum() / area[region].sum())
    assert 0.3 < stats["paint_removed_fraction"] < 0.7
    assert stats["putty_worn_through_fraction"] == 0.0 and stats["max_putty_depth_mm"] == pytest.approx(0.5, rel=0.02)
    assert stats["paint_removed_fraction_by_paint_mm"] == {"1.0": pytest.approx(stats["paint_removed_fraction"])}
    from geo_dmp_ros.experiments.removal import box_region

    box = box_region(flat, -0.01, -0.02, 0.0, 0.02)  # local = world here: x in [-10, 0] mm
    assert box.any() and np.all(flat.x[box.any(axis=0)] <= 0.0) and np.all(flat.x[box.any(axis=0)] >= -0.01)
    with pytest.raises(ValueError, match="need x0 < x1"):
        box_region(flat, 0.0, 0.0, -0.01, 0.01)
    with pytest.raises(ValueError, match="the region holds no cell"):
        region_stats(flat, np.zeros(flat.shape, bool))
