"""The coated part: paint maps, the craftsman's force over paint, the force field's step at the
paint boundary, and the press-on / release ramps left out of the force fit."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.core.coating import Coating, parse_paint_map
from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.core.surface_model import encode, pressing_mask
from geo_dmp_ros.experiments.force_step import measure_step
from geo_dmp_ros.core.craftsman import raster_pass


def test_paper_halves_and_the_craftsman_force() -> None:
    part = get_freeform_part("coated")
    assert part.coating is not None and part.coating.putty == pytest.approx(0.0025)
    xc, yc, _ = part.center
    y = np.array([-0.1, -0.01, 0.01, 0.1])
    # The left half as seen from the robot (y > 0) carries 2 mm, the right 1 mm.
    np.testing.assert_allclose(part.coating.paint_at(0.0 * y, y), [0.001, 0.001, 0.002, 0.002], atol=1e-9)
    np.testing.assert_allclose(part.force(xc + 0 * y, yc + y), [12.0, 12.0, 20.0, 20.0], atol=1e-6)
    layers = part.coating.layers(0.0, 0.05)
    np.testing.assert_allclose(layers, [0.002, 0.0025])
    # Same shape as the curved part: the coating does not move the surface the tool touches.
    curved = get_freeform_part("curved")
    assert part.height(0.62, 0.03) == curved.height(0.62, 0.03)


def test_paint_maps_from_specs_and_csv(tmp_path: Path) -> None:
    assert parse_paint_map("uniform:1.5")(np.zeros(3), np.zeros(3)) == pytest.approx(0.0015)
    csv = tmp_path / "paint.csv"
    rows = [f"{x},{y},{1.0 + x / 100.0}" for x in (-100, 0, 100) for y in (-100, 100)]
    csv.write_text("x_mm,y_mm,paint_mm\n" + "\n".join(rows) + "\n")
    coat = Coating.from_spec(str(csv), putty_mm=2.0)
    # Bilinear inside the grid, held at the edge value beyond it.
    np.testing.assert_allclose(coat.paint_at([-0.05, 0.05, 0.3], [0.0, 0.0, 0.0]), [0.0005, 0.0015, 0.002])
    for bad, what in (("halves:2", "halves:LEFT_MM,RIGHT_MM"), ("uniform:-1", ">= 0 mm"), ("stripes:1", "uniform:MM")):
        with pytest.raises(ValueError, match=what):
            parse_paint_map(bad)
    holey = tmp_path / "holey.csv"
    holey.write_text("x_mm,y_mm,paint_mm\n0,0,1\n0,10,1\n10,0,1\n20,0,1\n")
    with pytest.raises(ValueError, match="not a full regular grid"):
        parse_paint_map(str(holey))
    with pytest.raises(ValueError, match="putty thickness must be positive"):
        Coating.from_spec("uniform:1", putty_mm=0.0)


def test_pressing_mask_drops_the_ramps_only() -> None:
    n = 600
    f = np.full(n, 20.0)
    f[:30] = np.linspace(2.5, 20.0, 30)  # the press-on ramp
    f[-20:] = np.linspace(12.0, 1.0, 20)  # the release
    f[300:] = np.where(np.arange(300, n) < n - 20, 12.0, f[300:])  # a step down mid-pass stays
    keep = pressing_mask(f, np.zeros(n, int))
    first, last = np.flatnonzero(keep)[[0, -1]]
    assert 24 <= first <= 29  # the ramp passes 0.9 x 20 N at sample 27
    assert n - 20 <= last <= n - 18  # the release falls below 0.9 x 12 N at once
    assert keep[first:last + 1].all()
    # A pass without ramps keeps every point; passes are handled one by one.
    flat = np.full(100, 15.0)
    both = pressing_mask(np.concatenate([flat, f]), np.repeat([0, 1], [100, n]))
    assert both[:100].all() and (both[100:] == keep).all()


@pytest.fixture(scope="module")
def crossing_demos() -> list:
    """Seven craftsman passes along y over the coated part: each crosses the paint boundary."""
    return [raster_pass("coated", i, n_passes=7, direction="y", seed=3).nominal().passes()[0] for i in range(7)]


def test_encoded_force_keeps_the_paint_step(crossing_demos: list) -> None:
    part = get_freeform_part("coated")
    model = encode(crossing_demos)
    report = measure_step(model, part, crossing_demos)
    assert len(report.profiles) >= 15
    # Seen 15.9 mm median, 24.2 mm at most (the default force smoothing; the craftsman's own
    # step is 2-7 mm wide): the field blurs a step over about two kernel widths.
    assert report.width_median <= 0.018, report.to_dict()
    assert report.width_max <= 0.026, report.to_dict()
    # The fit follows what the craftsman did (seen 0.08 N RMS, 0.56 N max away from the step) ...
    assert report.fit_error_rms <= 0.2 and report.fit_error_max <= 1.0, report.to_dict()
    # ... and the design within his own +-10 % variation (seen 0.70 N RMS, 2.0 N max).
    assert report.design_error_rms <= 1.0 and report.design_error_max <= 2.5, report.to_dict()


def test_force_ramps_left_out_of_the_fit(crossing_demos: list) -> None:
    part = get_freeform_part("coated")
    with_ramps = measure_step(encode(crossing_demos, trim_force_ramps=False), part, crossing_demos)
    without = measure_step(encode(crossing_demos), part, crossing_demos)
    # Through the ramps the field falls off at every pass end (seen 14.9 N max against the design).
    assert with_ramps.design_error_max > 3 * without.design_error_max, (with_ramps.to_dict(), without.to_dict())


@pytest.mark.slow
def test_the_force_field_takes_the_paint_off_where_one_constant_force_does_not(crossing_demos: list) -> None:
    """Planned coverage of the demonstrated area, ground as if tracked perfectly (the removal
    model): with the encoded force the paint comes off both halves; with the demonstrations'
    mean force the thick half keeps paint (the failure the paper's force field avoids)."""
    from geo_dmp_ros.core.coverage import plan_coverage
    from geo_dmp_ros.core.removal import DISC, KP_DEFAULT
    from geo_dmp_ros.experiments import removal as rx

    model = encode(crossing_demos)
    results = {}
    for mode, force in (("field", None), ("mean", model.mean_force())):
        cov = plan_coverage(model, 0.015, edge_margin=0.0, constant_force=force)
        hmap = rx.removal_map("coated", cell=0.001)
        rx.grind_all([rx.planned_samples(cp.plan, f"pass {k}") for k, cp in enumerate(cov.passes)], hmap, DISC, KP_DEFAULT)
        results[mode] = rx.region_stats(hmap, rx.support_region(hmap, model, DISC.patch_radius))
    field, mean = results["field"], results["mean"]
    # Seen (1 mm cells, 13 passes): field 96.8 % of the paint off (thick half 95.1 %), putty cut 1.66 mm at
    # most; mean force (16 N) 84.3 % (thick half 69.0 %).
    assert field["paint_removed_fraction"] >= 0.93, results
    assert field["putty_worn_through_fraction"] <= 0.01 and mean["putty_worn_through_fraction"] <= 0.01, results
    thick = lambda r: r["paint_removed_fraction_by_paint_mm"]["2.0"]  # noqa: E731
    assert thick(field) >= 0.9 and thick(mean) <= 0.8, results
    assert thick(field) - thick(mean) >= 0.15, results
