"""Encoding a free-form surface from demonstrations and planning passes on it
(geo_dmp_ros.core.surface_model, geo_dmp_ros.core.surface_planner)."""
from __future__ import annotations

import numpy as np
import pytest

from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.demonstration import Demonstration
from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.core.surface_model import (encode, find_repeats, pool_demonstrations, thin_by_arc_length)
from geo_dmp_ros.core.surface_planner import plan_pass, plan_raster
from geo_dmp_ros.core.craftsman import SURFACE_EXPERIMENT_STYLE, line_demonstration, raster_demonstrations
from geo_dmp_ros.experiments.surface import pass_errors
from surface_helpers import outer_thirds

QUICK = SURFACE_EXPERIMENT_STYLE.replace(repeats=1, rate=50.0)
PART = get_freeform_part("gentle")


@pytest.fixture(scope="module")
def demos() -> list[Demonstration]:
    return raster_demonstrations(PART, np.random.default_rng(0), QUICK)


@pytest.fixture(scope="module")
def model(demos):
    return encode(demos)


def _local(x: float, y: float) -> np.ndarray:
    return PART.point(PART.center[0] + x, PART.center[1] + y)


def test_encoding_summary(model, demos) -> None:
    info = model.info
    assert info["demonstrations"] == len(demos) == info["passes"] == 14
    assert info["frame_kind"] == "pca" and model.frame.normal[2] > 0.995
    # The raster covers 0.29 m x 0.26 m (+ wobble); the support adds its radius around it.
    assert 0.29 * 0.26 < info["support_area_m2"] < 0.33 * 0.30
    assert 0.017 < info["density"]["gap_m"] < 0.021  # lines are 20 mm apart
    assert info["residuals"]["height_rms_m"] < 5e-4  # about the 0.3 mm sensor noise


def test_queries_match_the_design_inside_the_support(model) -> None:
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.12, 0.12, (300, 2)) + PART.center[:2]
    uv, _ = model.frame.to_uvh(PART.point(xy[:, 0], xy[:, 1]))
    p, q, f, n = model.query(uv)
    gx, gy = PART.gradient(p[:, 0], p[:, 1])
    normal_dist = (p[:, 2] - PART.height(p[:, 0], p[:, 1])) / np.sqrt(1 + gx**2 + gy**2)
    assert np.max(np.abs(normal_dist)) < 1e-3
    assert np.max(np.degrees(np.arccos(np.sum(n * PART.normal(p[:, 0], p[:, 1]), axis=1)))) < 3.0
    assert np.max(quat.angle_error_deg(PART.design_orientation(p[:, 0], p[:, 1]), q)) < 3.0
    assert np.max(np.abs(f - PART.force(p[:, 0], p[:, 1]))) < 2.0


def test_query_off_the_support_is_refused(model) -> None:
    uv, _ = model.frame.to_uvh(_local(0.0, 0.2)[None])
    with pytest.raises(ValueError, match="outside the demonstrated region"):
        model.query(uv)
    with pytest.raises(ValueError, match="NaN"):
        model.query(np.array([[np.nan, 0.0]]))


def test_support_allows_gaps_between_passes_but_not_extrapolation_outwards(model, demos) -> None:
    lines = np.sort([np.median(d.p[:, 1]) for d in demos]) - PART.center[1]
    mid = 0.5 * (lines[6] + lines[7])  # midway between two lines, about 10 mm from each
    between = model.frame.to_uvh(_local(0.0, mid)[None])[0]
    assert model.support.contains(between)[0]
    model.query(between)
    # The same distance outwards, beyond the outermost line, would be an extrapolation.
    outside = model.frame.to_uvh(_local(0.0, lines[-1] + (lines[7] - lines[6]) / 2)[None])[0]
    assert model.support.radius > model.support.distance(outside)[0] > model.support.edge_radius
    with pytest.raises(ValueError, match="beyond the edge of the demonstrated region"):
        model.query(outside)
    # A few millimetres outwards is still answered.
    rim = model.frame.to_uvh(_local(0.0, lines[-1] + 0.5 * model.support.edge_radius)[None])[0]
    assert model.support.contains(rim)[0]


def test_plan_pass_is_even_in_arc_length_on_the_surface(model) -> None:
    start, goal = _local(-0.1, -0.1), _local(0.1, 0.08)
    ref = plan_pass(model, start, goal, step=0.002, feed=0.04)
    steps = np.linalg.norm(np.diff(ref.p, axis=0), axis=1)
    assert np.std(steps) / np.mean(steps) < 0.01 and np.max(steps) <= 0.002 * 1.01
    assert ref.duration == pytest.approx(ref.path_length() / 0.04, rel=0.01)
    assert np.linalg.norm(ref.p[0] - start) < 1e-3 and np.linalg.norm(ref.p[-1] - goal) < 1e-3
    err = pass_errors(PART, ref)
    assert np.max(np.abs(err.position)) < 1.5e-3 and np.max(err.orientation) < 3.0
    # Orientation is sign-continuous (a Demonstration requirement the skill relies on).
    assert np.all(np.sum(ref.q[1:] * ref.q[:-1], axis=1) > 0)


def test_start_or_goal_off_the_part_is_refused(model) -> None:
    inside = _local(0.0, 0.0)
    with pytest.raises(ValueError, match="start .* outside the demonstrated region"):
        plan_pass(model, _local(0.0, 0.25), inside)
    with pytest.raises(ValueError, match="goal .* above the encoded surface"):
        plan_pass(model, inside, _local(0.05, 0.0) + [0.0, 0.0, 0.05])
    with pytest.raises(ValueError, match="less than two steps"):
        plan_pass(model, inside, inside)
    with pytest.raises(ValueError, match="finite point"):
        plan_pass(model, [np.nan, 0.0, 0.0], inside)
    with pytest.raises(ValueError, match="feed must be positive"):
        plan_pass(model, inside, _local(0.05, 0.0), feed=0.0)


def test_path_across_an_undemonstrated_gap_is_refused(demos) -> None:
    # Keep only the two outer thirds of every pass: nothing was demonstrated in between.
    gap_model = encode(outer_thirds(demos, PART.center[0]))
    plan_pass(gap_model, _local(-0.12, 0.0), _local(-0.07, 0.05))  # inside one patch: fine
    with pytest.raises(ValueError, match="straight path from start to goal .* outside the demonstrated region"):
        plan_pass(gap_model, _local(-0.1, 0.0), _local(0.1, 0.0))


def test_raster_covers_the_region_with_the_step_over(model) -> None:
    passes = plan_raster(model, _local(-0.1, 0.0), _local(0.1, 0.0), step_over=0.03)
    rows = np.array([np.median(p.p[:, 1]) for p in passes]) - PART.center[1]
    assert 8 <= len(passes) <= 10
    np.testing.assert_allclose(np.diff(rows), 0.03, atol=3e-3)
    directions = np.sign([p.p[-1, 0] - p.p[0, 0] for p in passes])
    assert np.all(directions[1:] == -directions[:-1])  # back and forth
    interior = np.abs(rows) < 0.12
    assert interior.sum() >= 7 and all(p.path_length() > 0.25 for p, i in zip(passes, interior) if i)
    for p in passes:
        uv, _ = model.frame.to_uvh(p.p)
        assert np.all(model.support.contains(uv))
    with pytest.raises(ValueError, match="step_over"):
        plan_raster(model, _local(-0.1, 0.0), _local(0.1, 0.0), step_over=0.0)


def test_nan_demonstrations_are_refused(demos) -> None:
    d = demos[0]
    p = d.p.copy()
    p[5, 1] = np.nan
    with pytest.raises(ValueError, match="demonstration 1: positions contain NaN"):
        encode([demos[1], Demonstration(d.t, p, d.q, d.fn)])
    with pytest.raises(ValueError, match="no demonstrations"):
        encode([])
    with pytest.raises(ValueError, match="unknown orientation method"):
        encode(demos, orientation_method="slerp")


def _tube_demos() -> list[Demonstration]:
    """Passes along x over a half tube of radius 50 mm, tool along the inward normal."""
    out = []
    for phi in np.linspace(0.1, np.pi - 0.1, 12):
        x = np.linspace(0.5, 0.7, 150)
        p = np.column_stack([x, 0.05 * np.cos(phi) * np.ones(150), 0.2 + 0.05 * np.sin(phi) * np.ones(150)])
        n = np.array([0.0, np.cos(phi), np.sin(phi)])
        q = quat.frame_from_z_and_x(np.broadcast_to(-n, (150, 3)), np.broadcast_to([1.0, 0.0, 0.0], (150, 3)))
        out.append(Demonstration.from_arrays(np.linspace(0, 5, 150), p, q, np.full(150, 10.0)))
    return out


def test_non_height_field_data_are_refused() -> None:
    with pytest.raises(ValueError, match="no projection plane works.*not a height field"):
        encode(_tube_demos())


def test_a_tilted_part_is_encoded_over_its_own_plane(demos) -> None:
    rot_q = quat.from_axis_angle([0.0, 1.0, 0.0], np.radians(35.0))
    rot = quat.to_matrix(rot_q)
    pivot = np.asarray(PART.center)
    tilted = [Demonstration.from_arrays(d.t, (d.p - pivot) @ rot.T + pivot, quat.multiply(rot_q, d.q), d.fn) for d in demos]
    m = encode(tilted)
    assert m.frame.kind == "pca"
    assert np.degrees(np.arccos(m.frame.normal @ rot[:, 2])) < 3.0
    start = (_local(-0.1, -0.05) - pivot) @ rot.T + pivot
    goal = (_local(0.1, 0.05) - pivot) @ rot.T + pivot
    ref = plan_pass(m, start, goal)
    back = Demonstration.from_arrays(ref.t, (ref.p - pivot) @ rot + pivot, quat.multiply(quat.conjugate(rot_q), ref.q), ref.fn)
    err = pass_errors(PART, back)
    assert np.max(np.abs(err.position)) < 1.5e-3 and np.max(err.orientation) < 3.0


def test_repeats_are_found_and_merged_by_dtw() -> None:
    rng = np.random.default_rng(2)
    style = SURFACE_EXPERIMENT_STYLE.replace(rate=50.0)
    x0, x1 = PART.center[0] - 0.1, PART.center[0] + 0.1
    a = line_demonstration(PART, rng, PART.center[1], x0, x1, style)
    b = line_demonstration(PART, rng, PART.center[1], x0, x1, style)
    c = line_demonstration(PART, rng, PART.center[1] + 0.02, x0, x1, style)
    back = Demonstration(b.t[-1] - b.t[::-1], b.p[::-1], b.q[::-1], b.fn[::-1])  # the same line, run back
    assert sorted(map(sorted, find_repeats([a, b, c, back], tol=0.006))) == [[0, 1, 3], [2]]
    merged = pool_demonstrations([a, b, c, back], spacing=0.001)
    assert merged.pass_id.max() + 1 == 2
    kept = pool_demonstrations([a, b, c, back], spacing=0.001, merge_repeats=False)
    assert kept.pass_id.max() + 1 == 4 and len(kept) > 1.9 * len(merged)


def test_thinning_keeps_one_sample_per_spacing(demos) -> None:
    d = demos[0]
    thin = thin_by_arc_length(d, 0.005)
    steps = np.linalg.norm(np.diff(thin.p, axis=0), axis=1)
    # The recorded path length is inflated by sensor noise; the pass is 0.29 m long along x.
    assert abs(len(thin) - 0.29 / 0.005) < 6
    assert np.median(steps) == pytest.approx(0.005, rel=0.2)
    assert thin_by_arc_length(d, 0.0) is d
