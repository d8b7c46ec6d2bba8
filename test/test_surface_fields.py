"""Pieces of the surface encoder: batched Karcher means, projection frames and the height-field
check, the 2-D kernel fields (LWR and ridge), the orientation field."""
from __future__ import annotations

import numpy as np
import pytest

from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.karcher import grouped_intrinsic_mean, padded_intrinsic_mean
from geo_dmp_ros.core.kernel_field import KernelGrid, fit_field, fit_lwr, fit_ridge, make_grid
from geo_dmp_ros.core.orientation_field import OrientationField, surface_frames
from geo_dmp_ros.core.projection_frame import (ProjectionFrame, check_height_field, frame_from_normal, frame_pca,
                                               frame_xoy)


# ------------------------------------------------------------------------------- Karcher means

def _random_cluster(rng: np.random.Generator, n: int, spread: float) -> np.ndarray:
    centre = quat.exp(rng.normal(0.0, 1.0, 3))
    q = quat.multiply(centre, quat.exp(rng.normal(0.0, spread, (n, 3))))
    # Random signs: the mean must not care about the double cover.
    return q * rng.choice([-1.0, 1.0], size=(n, 1))


def test_grouped_mean_equals_the_one_set_mean_per_group() -> None:
    rng = np.random.default_rng(0)
    sets = [_random_cluster(rng, int(rng.integers(1, 30)), 0.3) for _ in range(12)]
    weights = [rng.uniform(0.1, 1.0, len(s)) for s in sets]
    q = np.concatenate(sets)
    w = np.concatenate(weights)
    g = np.concatenate([np.full(len(s), k) for k, s in enumerate(sets)])
    perm = rng.permutation(len(q))  # group members need not be contiguous
    got = grouped_intrinsic_mean(q[perm], g[perm], len(sets), weights=w[perm])
    for k, (s, ws) in enumerate(zip(sets, weights)):
        assert quat.distance(got[k], quat.intrinsic_mean(s, ws)) < 1e-8


def test_padded_mean_ignores_padding_and_matches_grouped() -> None:
    rng = np.random.default_rng(1)
    q = np.stack([_random_cluster(rng, 8, 0.2) for _ in range(5)])
    w = rng.uniform(0.1, 1.0, (5, 8))
    w[:, 5:] = 0.0
    q[:, 5:] = quat.exp(rng.normal(0.0, 2.0, (5, 3, 3)))  # garbage where the weight is 0
    got = padded_intrinsic_mean(q, w)
    for k in range(5):
        assert quat.distance(got[k], quat.intrinsic_mean(q[k, :5], w[k, :5])) < 1e-8


def test_karcher_refusals() -> None:
    q = quat.exp(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="no sample with positive weight"):
        grouped_intrinsic_mean(q, np.array([0, 0, 0]), 2)
    with pytest.raises(ValueError, match="out of range"):
        grouped_intrinsic_mean(q, np.array([0, 1, 5]), 2)
    with pytest.raises(ValueError, match="NaN"):
        grouped_intrinsic_mean(np.full((3, 4), np.nan), np.array([0, 0, 0]), 1)
    with pytest.raises(ValueError, match="no positive weight"):
        padded_intrinsic_mean(q[None], np.zeros((1, 3)))


# ------------------------------------------------------------------------ projection frames

def _rotation(axis, angle_deg) -> np.ndarray:
    return quat.to_matrix(quat.from_axis_angle(axis, np.radians(angle_deg)))


def test_frame_round_trip_and_normals() -> None:
    rng = np.random.default_rng(2)
    pts = rng.normal(0.0, 0.1, (50, 3))
    fr = frame_from_normal(pts, [0.3, -0.2, 1.0], "mean_normal", scale=(2.0, 0.5))
    uv, h = fr.to_uvh(pts)
    np.testing.assert_allclose(fr.to_world(uv, h), pts, atol=1e-12)
    # The normal of h = a u + b v: perpendicular to both surface tangents.
    a, b = 0.2, -0.4
    n = fr.normal_to_world(a, b)
    t_u = fr.to_world([1.0, 0.0], a) - fr.to_world([0.0, 0.0], 0.0)
    t_v = fr.to_world([0.0, 1.0], b) - fr.to_world([0.0, 0.0], 0.0)
    assert abs(n @ t_u) < 1e-12 and abs(n @ t_v) < 1e-12 and n @ fr.normal > 0
    with pytest.raises(ValueError, match="orthonormal"):
        ProjectionFrame(np.zeros(3), 2 * np.eye(3), np.ones(2))
    with pytest.raises(ValueError, match="NaN"):
        frame_xoy(np.array([[0.0, np.nan, 0.0]]))


def test_pca_frame_finds_a_tilted_plane() -> None:
    rng = np.random.default_rng(3)
    local = np.column_stack([rng.uniform(-0.15, 0.15, (400, 2)), rng.normal(0.0, 1e-3, 400)])
    rot = _rotation([1.0, 1.0, 0.0], 50.0)
    pts = local @ rot.T + [0.6, 0.0, 0.3]
    fr = frame_pca(pts, outward_hint=rot[:, 2])
    assert np.degrees(np.arccos(fr.normal @ rot[:, 2])) < 0.5
    with pytest.raises(ValueError, match="collinear"):
        frame_pca(np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0]))


def _dome(n: int = 3000, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.1, 0.1, (n, 2))
    z = 0.03 * np.exp(-np.sum(xy**2, axis=1) / 0.05**2)
    grad = -2 * xy / 0.05**2 * z[:, None]
    nrm = np.column_stack([-grad, np.ones(n)])
    return np.column_stack([xy, z]), nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def test_height_field_check_accepts_a_dome_and_refuses_folds() -> None:
    pts, nrm = _dome()
    check_height_field(frame_xoy(pts), pts, nrm)
    # A half tube lying along x: its flanks face sideways, the tool axes are far from the normal.
    rng = np.random.default_rng(5)
    phi = rng.uniform(0.0, np.pi, 2000)
    tube = np.column_stack([rng.uniform(-0.1, 0.1, 2000), 0.05 * np.cos(phi), 0.05 * np.sin(phi)])
    tube_n = np.column_stack([np.zeros(2000), np.cos(phi), np.sin(phi)])
    with pytest.raises(ValueError, match="not a height field.*tool axes"):
        check_height_field(frame_xoy(tube), tube, tube_n)
    # Two layers over the same place (a fold seen from above, normals all upward).
    two = np.concatenate([pts, pts + [0.0, 0.0, 0.03]])
    with pytest.raises(ValueError, match="two layers"):
        check_height_field(frame_xoy(two), two, np.concatenate([nrm, nrm]))


# ----------------------------------------------------------------------------- kernel fields

def _quadratic(uv: np.ndarray) -> np.ndarray:
    return 2.0 * uv[:, 0] ** 2 + 1.5 * uv[:, 1] ** 2 - 0.1 * uv[:, 0]


def _raster_uv(step: float = 0.02, along: float = 0.001) -> np.ndarray:
    u = np.arange(-0.12, 0.12 + 1e-9, along)
    v = np.arange(-0.12, 0.12 + 1e-9, step)
    uu, vv = np.meshgrid(u, v)
    return np.column_stack([uu.ravel(), vv.ravel()])


def test_ridge_is_far_less_biased_than_lwr_on_a_curved_field() -> None:
    uv = _raster_uv()
    z = _quadratic(uv)
    grid = make_grid(uv, 0.02 / 3.5)
    probe = np.random.default_rng(6).uniform(-0.1, 0.1, (500, 2))  # between the rows too
    err_lwr = np.max(np.abs(fit_lwr(grid, uv, z)(probe) - _quadratic(probe)))
    err_ridge = np.max(np.abs(fit_ridge(grid, uv, z, 0.6 * 0.02 / 3.5)(probe) - _quadratic(probe)))
    assert err_ridge < 1e-4  # 0.1 mm on a field spanning 50 mm
    assert err_ridge < 0.2 * err_lwr


def test_gradient_matches_finite_differences_and_field_is_continuous() -> None:
    uv = _raster_uv()
    field = fit_ridge(make_grid(uv, 0.006), uv, np.sin(20 * uv[:, 0]) * 0.01, 0.003)
    q = np.random.default_rng(7).uniform(-0.1, 0.1, (200, 2))
    _, grad = field.value_and_gradient(q)
    eps = 1e-7
    fd = np.column_stack([(field(q + [eps, 0]) - field(q - [eps, 0])) / (2 * eps),
                          (field(q + [0, eps]) - field(q - [0, eps])) / (2 * eps)])
    np.testing.assert_allclose(grad, fd, atol=1e-6)
    # Truncated kernels are shifted to zero at the cutoff: no jumps where the window moves.
    line = np.column_stack([np.linspace(-0.1, 0.1, 20001), np.full(20001, 0.013)])
    _, g_line = field.value_and_gradient(line)
    step = line[1, 0] - line[0, 0]
    assert np.max(np.abs(np.diff(field(line)))) <= 1.01 * np.max(np.abs(g_line[:, 0])) * step


def test_the_gradient_is_continuous_where_kernels_enter_and_leave_the_window() -> None:
    """The c1 taper: along a line, the gradient changes from one point to the next by no more
    than a few times its typical change; with the value-only c0 taper it jumps at cutoffs."""
    uv = _raster_uv()
    z = np.sin(20 * uv[:, 0]) * 0.01 + 0.002 * uv[:, 1]
    line = np.column_stack([np.linspace(-0.08, 0.08, 16001), np.full(16001, 0.013)])
    jumps = {}
    for taper in ("c1", "c0"):
        g0 = make_grid(uv, 0.006)
        grid = KernelGrid(g0.lo, g0.step, g0.shape, g0.width, g0.cutoff, taper)
        field = fit_ridge(grid, uv, z, 0.003)
        _, g = field.value_and_gradient(line)
        d1 = np.abs(np.diff(g[:, 1]))  # the v-slope along u
        jumps[taper] = d1.max() / np.percentile(d1, 90)
    assert jumps["c1"] < 10.0 < 100.0 < jumps["c0"], jumps
    # Models written before the taper existed read back as c0.
    d = grid.to_dict()
    assert d["taper"] == "c0"
    del d["taper"]
    assert KernelGrid.from_dict(d).taper == "c0"
    assert KernelGrid.from_dict({**d, "taper": "c1"}).taper == "c1"


def test_kernel_refusals() -> None:
    uv = _raster_uv()
    with pytest.raises(ValueError, match="exceed the limit"):
        make_grid(uv, 1e-4)
    with pytest.raises(ValueError, match="positive"):
        make_grid(uv, -1.0)
    grid = make_grid(uv, 0.01)
    bad = np.zeros(len(uv))
    bad[3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fit_ridge(grid, uv, bad, 0.005)
    with pytest.raises(ValueError, match="smoothing"):
        fit_ridge(grid, uv, np.zeros(len(uv)), 0.0)
    with pytest.raises(ValueError, match="unknown fit method"):
        fit_field("spline", grid, uv, np.zeros(len(uv)), 0.005)
    with pytest.raises(ValueError, match="outside every kernel"):
        grid.design(np.array([[5.0, 5.0]]))
    with pytest.raises(ValueError):
        KernelGrid(np.zeros(2), np.zeros(2), (3, 3), np.ones(2))


def test_evaluation_touches_a_fixed_window_of_kernels() -> None:
    """Cost per query is independent of the grid size: the O(N) claim of the encoder."""
    small = KernelGrid(np.zeros(2), np.full(2, 0.01), (10, 10), np.full(2, 0.01))
    large = KernelGrid(np.zeros(2), np.full(2, 0.01), (200, 200), np.full(2, 0.01))
    q = np.array([[0.05, 0.05]])
    assert small.basis(q)[1].shape == large.basis(q)[1].shape == (1, 49)


# ------------------------------------------------------------------------ orientation field

def test_relative_orientation_removes_the_curvature_bias() -> None:
    """On a dome, demonstrations held exactly along the normal: the paper's mean tilts the tool
    towards the neighbourhood's average normal where the neighbours lie on one side; the
    relative field re-applies the query's own normal frame."""
    pts, nrm = _dome(6000)
    fr = frame_xoy(pts)
    q_demo = surface_frames(fr, nrm)  # tool exactly along the inward normal
    radius = 0.02
    mean_f = OrientationField.build("mean", pts, q_demo, radius)
    rel_f = OrientationField.build("relative", pts, q_demo, radius, frames=q_demo)
    # Queries near the edge of the data on the dome's flank: one-sided neighbourhoods.
    qp_xy = np.column_stack([np.full(20, 0.099), np.linspace(-0.05, 0.05, 20)])
    qz = 0.03 * np.exp(-np.sum(qp_xy**2, axis=1) / 0.05**2)
    grad = -2 * qp_xy / 0.05**2 * qz[:, None]
    qn = np.column_stack([-grad, np.ones(20)])
    qn /= np.linalg.norm(qn, axis=1, keepdims=True)
    qpts = np.column_stack([qp_xy, qz])
    truth = surface_frames(fr, qn)
    err_mean = quat.angle_error_deg(truth, mean_f.evaluate(qpts))
    err_rel = quat.angle_error_deg(truth, rel_f.evaluate(qpts, surface_frames(fr, qn)))
    assert np.max(err_rel) < 1e-6
    assert np.max(err_mean) > 1.0


def test_orientation_field_refuses_queries_without_neighbours() -> None:
    pts, nrm = _dome(500)
    f = OrientationField.build("mean", pts, surface_frames(frame_xoy(pts), nrm), 0.01)
    with pytest.raises(ValueError, match="outside the support"):
        f.evaluate([[0.5, 0.5, 0.0]])
    rel = OrientationField.build("relative", pts, surface_frames(frame_xoy(pts), nrm), 0.01,
                                 frames=surface_frames(frame_xoy(pts), nrm))
    with pytest.raises(ValueError, match="needs the surface frames"):
        rel.evaluate(pts[:2])
    with pytest.raises(ValueError, match="unknown orientation method"):
        OrientationField.build("euclid", pts, surface_frames(frame_xoy(pts), nrm), 0.01)
