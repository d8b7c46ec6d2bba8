"""A small run of the surface experiment: the accuracy targets hold on a built-in surface."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from geo_dmp_ros.experiments.surface import TARGET_ORIENTATION_DEG, TARGET_POSITION_MM, run_surface_experiment


@pytest.mark.slow
def test_quick_experiment_meets_the_targets_on_the_dome(tmp_path: Path) -> None:
    payload = run_surface_experiment(tmp_path, seed=1, parts=["curved"], quick=True, plots=False)
    res = payload["parts"]["curved"]["methods"]
    default, paper = res["default"], res["paper"]
    # The targets (the paper reached 3 mm / 8 deg) with 0.3 mm and 2-3 deg of noise.
    assert default["pos_max_mm"] <= TARGET_POSITION_MM
    assert default["ori_max_deg"] <= TARGET_ORIENTATION_DEG
    # The defaults beat the paper's LWR + raw intrinsic mean on the strongly curved part.
    assert default["pos_max_mm"] < 0.5 * paper["pos_max_mm"]
    assert default["ori_max_deg"] < paper["ori_max_deg"]
    assert default["force_rms_n"] < 1.0
    # Every crossing pass was planned and is reported.
    assert set(default["per_pass"]) == {p["name"] for p in payload["passes"]}
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["meets_targets"]["default"] is True
    assert "| curved | default |" in (tmp_path / "results.md").read_text()


def test_plots_are_written(tmp_path: Path) -> None:
    from geo_dmp_ros.core.parts import get_freeform_part
    import numpy as np
    from geo_dmp_ros.core.surface_model import encode
    from geo_dmp_ros.core.surface_planner import plan_pass
    from geo_dmp_ros.core.craftsman import SURFACE_EXPERIMENT_STYLE, raster_demonstrations
    from geo_dmp_ros.experiments.surface import crossing_passes
    from geo_dmp_ros.experiments.surface_plots import plot_fields, plot_passes

    part = get_freeform_part("gentle")
    demos = raster_demonstrations(part, np.random.default_rng(0),
                                  SURFACE_EXPERIMENT_STYLE.replace(repeats=1, rate=30.0, pass_spacing=0.03))
    model = encode(demos)
    refs = [plan_pass(model, a, b) for _, a, b in crossing_passes(part)[:2]]
    plot_fields(tmp_path / "f.png", part, model, demos)
    plot_passes(tmp_path / "p.png", part, demos, refs, ["a1", "a2"])
    for name in ("f.png", "p.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
