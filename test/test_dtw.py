"""DTW alignment and the DTW mean of repeated demonstrations (geo_dmp_ros.core.dtw)."""
from __future__ import annotations

import numpy as np
import pytest

from geo_dmp_ros.core import dtw as dtw_mod
from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.demonstration import Demonstration
from geo_dmp_ros.core.dtw import dtw_align, dtw_mean


def _brute_force_cost(a: np.ndarray, b: np.ndarray) -> float:
    """The textbook O(N M) recursion, cell by cell, as an independent check."""
    n, m = len(a), len(b)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(n):
        for j in range(m):
            c = float(np.linalg.norm(a[i] - b[j]))
            acc[i + 1, j + 1] = c + min(acc[i, j], acc[i, j + 1], acc[i + 1, j])
    return float(acc[n, m])


def _curve(s: np.ndarray) -> np.ndarray:
    return np.stack([0.3 * s, 0.05 * np.sin(4 * s), 0.01 * s**2], axis=1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cost_equals_brute_force_and_path_is_valid(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(int(rng.integers(2, 40)), 3))
    b = rng.normal(size=(int(rng.integers(2, 40)), 3))
    al = dtw_align(a, b)
    assert al.cost == pytest.approx(_brute_force_cost(a, b), rel=1e-12)
    # The path's own cost is the reported cost, and it is a valid monotone path.
    assert al.cost == pytest.approx(np.linalg.norm(a[al.index_a] - b[al.index_b], axis=1).sum(), rel=1e-12)
    assert (al.index_a[0], al.index_b[0]) == (0, 0)
    assert (al.index_a[-1], al.index_b[-1]) == (len(a) - 1, len(b) - 1)
    steps = np.stack([np.diff(al.index_a), np.diff(al.index_b)], axis=1)
    assert {tuple(s) for s in steps} <= {(1, 0), (0, 1), (1, 1)}


def test_recovers_a_time_warp() -> None:
    s = np.linspace(0.0, 1.0, 400)
    warped = np.linspace(0.0, 1.0, 300) ** 1.6  # slow start, fast end
    al = dtw_align(_curve(s), _curve(warped))
    # Matched samples lie at nearly the same place on the curve (sampling 2.5 mm apart at most).
    assert np.max(np.abs(s[al.index_a] - warped[al.index_b])) < 0.02
    assert al.mean_cost < 1e-3


def test_band_matches_full_search_when_the_path_is_inside_it() -> None:
    s = np.linspace(0.0, 1.0, 300)
    a, b = _curve(s), _curve(np.linspace(0.0, 1.0, 320) ** 1.1)
    full = dtw_align(a, b)
    banded = dtw_align(a, b, band=0.2)
    assert banded.cost == pytest.approx(full.cost, rel=1e-12)
    np.testing.assert_array_equal(banded.index_a, full.index_a)


def test_orientation_term_aligns_rotations_in_place() -> None:
    # Positions do not move; only the rotation progresses, at different rates.
    angles_a = np.linspace(0.0, 1.0, 50)
    angles_b = np.linspace(0.0, 1.0, 80) ** 2
    qa = quat.from_axis_angle([0, 0, 1], angles_a)
    qb = quat.from_axis_angle([0, 0, 1], angles_b)
    pa, pb = np.zeros((50, 3)), np.zeros((80, 3))
    al = dtw_align(pa, pb, qa, qb, rot_weight=0.1)
    assert np.max(np.abs(angles_a[al.index_a] - angles_b[al.index_b])) < 0.05
    # Without the orientation term every pairing costs 0: nothing constrains the match.
    assert dtw_align(pa, pb).cost == 0.0


def test_refusals() -> None:
    good = np.zeros((5, 3))
    with pytest.raises(ValueError, match="NaN"):
        dtw_align(np.full((3, 3), np.nan), good)
    with pytest.raises(ValueError, match="shape"):
        dtw_align(np.zeros((3, 2)), good)
    with pytest.raises(ValueError, match="rot_weight > 0 needs"):
        dtw_align(good, good, rot_weight=1.0)
    with pytest.raises(ValueError, match="rot_weight"):
        dtw_align(good, good, rot_weight=-1.0)
    with pytest.raises(ValueError, match="band"):
        dtw_align(good, good, band=0.0)


def test_refuses_matrices_beyond_the_memory_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(dtw_mod, "MAX_CELLS", 100)
    with pytest.raises(ValueError, match="decimate"):
        dtw_align(np.zeros((20, 3)), np.zeros((20, 3)))


def _true_q(u: np.ndarray) -> np.ndarray:
    return quat.from_axis_angle([1.0, 0.2, 0.0], 0.5 * u)


def _noisy_repeat(rng: np.random.Generator, n: int, warp: float, noise: float) -> tuple[Demonstration, np.ndarray]:
    u = np.linspace(0.0, 1.0, n) ** warp
    p = _curve(u) + rng.normal(0.0, noise, (n, 3))
    q = quat.multiply(_true_q(u), quat.exp(rng.normal(0.0, 0.01, (n, 3))))
    f = 10.0 + 5.0 * u + rng.normal(0.0, 0.5, n)
    t = np.linspace(0.0, 5.0, n) + 2.0  # starts at 2 s: the mean's time starts at 0
    return Demonstration.from_arrays(t, p, q, f), u


def test_mean_of_repeats_is_closer_to_the_truth_than_each_repeat() -> None:
    rng = np.random.default_rng(3)
    noise = 1e-3
    made = [_noisy_repeat(rng, n, w, noise) for n, w in ((300, 1.0), (340, 1.3), (280, 0.8), (320, 1.1))]
    demos = [d for d, _ in made]
    mean = dtw_mean(demos)

    def dist_to_curve(p: np.ndarray) -> np.ndarray:
        dense = _curve(np.linspace(0.0, 1.0, 20001))
        from scipy.spatial import cKDTree

        return cKDTree(dense).query(p)[0]

    err_mean = np.sqrt(np.mean(dist_to_curve(mean.p) ** 2))
    err_each = [np.sqrt(np.mean(dist_to_curve(d.p) ** 2)) for d in demos]
    assert err_mean < 0.7 * min(err_each)
    assert mean.t[0] == 0.0 and np.all(np.diff(mean.t) > 0)
    assert len(mean) == 300  # the (lower) median-length demonstration seeds the mean
    # Orientation and force are averaged too: less noise than any single repeat.
    u_est = np.clip(mean.p[:, 0] / 0.3, 0.0, 1.0)
    rms_ori_each = [np.sqrt(np.mean(quat.angle_error_deg(_true_q(u), d.q) ** 2)) for d, u in made]
    rms_ori_mean = np.sqrt(np.mean(quat.angle_error_deg(_true_q(u_est), mean.q) ** 2))
    assert rms_ori_mean < 0.7 * min(rms_ori_each)
    rms_f_each = [np.sqrt(np.mean((d.fn - (10.0 + 5.0 * u)) ** 2)) for d, u in made]
    assert np.sqrt(np.mean((mean.fn - (10.0 + 5.0 * u_est)) ** 2)) < 0.7 * min(rms_f_each)


def test_mean_of_one_demonstration_is_itself_and_refusals() -> None:
    d, _ = _noisy_repeat(np.random.default_rng(0), 50, 1.0, 1e-3)
    m = dtw_mean([d])
    np.testing.assert_allclose(m.p, d.p)
    assert m.t[0] == 0.0
    with pytest.raises(ValueError, match="no demonstrations"):
        dtw_mean([])
    with pytest.raises(ValueError, match="out of range"):
        dtw_mean([d, d], reference=5)
    with pytest.raises(ValueError, match="iterations"):
        dtw_mean([d, d], iterations=0)
