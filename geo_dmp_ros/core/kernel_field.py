"""A scalar field over (u, v) as a normalized two-dimensional Gaussian kernel sum (eqs. 3-4).

    S(u, v) = sum_g w_g psi_g(u, v) / sum_g psi_g(u, v)

with centres c_g on a uniform I x J grid and diagonal widths (sigma_u, sigma_v) from the grid
spacing. Each kernel is truncated at ``cutoff`` widths, with its value *and slope* taken to 0
there (``taper`` "c1": the Gaussian minus its tangent in rho^2 at the cutoff), so the field and
its gradient are continuous. (A value-only shift, "c0", the form of models saved before the
taper existed, leaves the gradient a step wherever a kernel enters or leaves a window: the
encoded surface normal jumped by 0.1-0.3 deg every few millimetres along a pass, and against
the cell's stiff contact that alone raised the force error of a grind from 0.4 to 1.4 N RMS.)
A query touches only the (2 r_u + 1)(2 r_v + 1) kernels of the
window around its nearest centre, so evaluation is O(1) per query and fitting is O(N) in the
number of data points (a sparse design matrix).

Two ways to fit the weights on the same basis:

* ``lwr``: the paper's locally weighted regression, w_g = sum_k psi_g(k) z_k / sum_k psi_g(k):
  a kernel smoother, cheap, but biased wherever the field curves (it averages over a kernel
  width twice: once in the weights, once in the normalized sum).
* ``ridge``: regularized least squares, min_w (1/N) |Phi w - z|^2 + l^4 mean_g |D^2 w|_g^2
  (+ a vanishing anchor to the LWR weights), Phi the normalized basis, D^2 the second
  differences of the weight grid in field units per m^2. The smoothing length l (metres)
  bounds how sharply the field may bend; kernels with little data are filled in by the
  curvature penalty instead of being left to noise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

Array = NDArray[np.float64]

FIT_METHODS = ("lwr", "ridge")


@dataclass(frozen=True)
class KernelGrid:
    """Centres and widths of the kernels.

    Attributes
    ----------
    lo : ndarray, shape (2,)
        (u, v) of the centre with index (0, 0).
    step : ndarray, shape (2,)
        Grid spacing (du, dv), same units as (u, v) (metres by default).
    shape : tuple of int
        (I, J): kernel counts along u and v.
    width : ndarray, shape (2,)
        Kernel widths (sigma_u, sigma_v); psi = exp(-0.5 ((du/su)^2 + (dv/sv)^2)).
    cutoff : float
        Truncation radius in widths.
    taper : {"c1", "c0"}
        How a kernel reaches 0 at the cutoff: value and slope ("c1"), or value only ("c0",
        read from model files written before the taper existed).
    """

    lo: Array
    step: Array
    shape: tuple[int, int]
    width: Array
    cutoff: float = 3.0
    taper: str = "c1"

    def __post_init__(self) -> None:
        lo = np.asarray(self.lo, float)
        step = np.asarray(self.step, float)
        width = np.asarray(self.width, float)
        shape = tuple(int(s) for s in self.shape)
        if lo.shape != (2,) or step.shape != (2,) or width.shape != (2,) or len(shape) != 2:
            raise ValueError("KernelGrid: lo, step, width must be 2-vectors and shape a pair")
        if not (np.all(np.isfinite(lo)) and np.all(step > 0) and np.all(width > 0) and min(shape) >= 1):
            raise ValueError(f"KernelGrid: need finite lo, positive step and width, shape >= 1; got {lo}, {step}, {width}, {shape}")
        if not (np.isfinite(self.cutoff) and self.cutoff >= 1.0):
            raise ValueError(f"KernelGrid: cutoff must be >= 1 width, got {self.cutoff}")
        if self.taper not in ("c1", "c0"):
            raise ValueError(f"KernelGrid: taper must be 'c1' or 'c0', got {self.taper!r}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "step", step)
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "shape", shape)

    @property
    def size(self) -> int:
        """Number of kernels I * J."""
        return self.shape[0] * self.shape[1]

    @property
    def radius(self) -> tuple[int, int]:
        """Window half-size in grid cells along u and v."""
        r = np.ceil(self.cutoff * self.width / self.step).astype(int)
        return int(r[0]), int(r[1])

    def centres(self) -> Array:
        """Kernel centres, shape (I * J, 2), index g = i * J + j."""
        iu, iv = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        return self.lo + np.stack([iu.ravel(), iv.ravel()], axis=1) * self.step

    def contains(self, uv: ArrayLike) -> Array:
        """Whether (u, v) (..., 2) lies within the centre grid's rectangle."""
        x = np.asarray(uv, float)
        hi = self.lo + (np.asarray(self.shape) - 1) * self.step
        return np.all((x >= self.lo - 0.5 * self.step) & (x <= hi + 0.5 * self.step), axis=-1)

    def basis(self, uv: ArrayLike, derivatives: bool = False) -> tuple[NDArray[np.intp], Array, Array | None]:
        """Truncated kernel values of the window around each query.

        Parameters
        ----------
        uv : array_like, shape (Q, 2)
        derivatives : bool
            Also return d psi / d(u, v).

        Returns
        -------
        index : ndarray of int, shape (Q, K)
            Kernel indices g (0 where the window leaves the grid; the value there is 0).
        psi : ndarray, shape (Q, K)
            Unnormalized truncated kernel values.
        dpsi : ndarray, shape (Q, K, 2) or None
        """
        x = np.asarray(uv, float)
        if x.ndim != 2 or x.shape[1] != 2:
            raise ValueError(f"KernelGrid.basis: expected uv of shape (Q, 2), got {x.shape}")
        ru, rv = self.radius
        ou, ov = np.meshgrid(np.arange(-ru, ru + 1), np.arange(-rv, rv + 1), indexing="ij")
        ou, ov = ou.ravel(), ov.ravel()
        near = np.rint((x - self.lo) / self.step).astype(np.int64)
        iu = near[:, :1] + ou
        iv = near[:, 1:] + ov
        inside = (iu >= 0) & (iu < self.shape[0]) & (iv >= 0) & (iv < self.shape[1])
        du = (x[:, :1] - (self.lo[0] + iu * self.step[0])) / self.width[0]
        dv = (x[:, 1:] - (self.lo[1] + iv * self.step[1])) / self.width[1]
        rho2 = du * du + dv * dv
        c2 = self.cutoff**2
        floor = np.exp(-0.5 * c2)
        gauss = np.exp(-0.5 * rho2)
        live = inside & (rho2 < c2)
        if self.taper == "c1":
            # exp(-s/2) minus its tangent at s = c^2 (s = rho^2): >= 0 by convexity, 0 with zero
            # slope at the cutoff; scaled to 1 at the centre.
            norm = 1.0 / (1.0 - floor * (1.0 + 0.5 * c2))
            psi = np.where(live, (gauss - floor * (1.0 + 0.5 * (c2 - rho2))) * norm, 0.0)
            slope = np.where(live, (gauss - floor) * norm, 0.0)  # -2 d psi / d s
        else:
            norm = 1.0 / (1.0 - floor)
            psi = np.where(live, (gauss - floor) * norm, 0.0)
            slope = np.where(live, gauss * norm, 0.0)
        index = np.where(inside, iu * self.shape[1] + iv, 0).astype(np.intp)
        dpsi = None
        if derivatives:
            dpsi = np.stack([-slope * du / self.width[0], -slope * dv / self.width[1]], axis=-1)
        return index, psi, dpsi

    def design(self, uv: ArrayLike) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """Sparse normalized basis Phi (N, G) and unnormalized Psi (N, G) at the data."""
        index, psi, _ = self.basis(uv)
        total = psi.sum(axis=1)
        if np.any(total <= 0):
            k = int(np.flatnonzero(total <= 0)[0])
            raise ValueError(f"KernelGrid.design: data point {k} lies outside every kernel")
        n, k = psi.shape
        rows = np.repeat(np.arange(n), k)
        shape = (n, self.size)
        raw = sp.csr_matrix((psi.ravel(), (rows, index.ravel())), shape=shape)
        phi = sp.csr_matrix(((psi / total[:, None]).ravel(), (rows, index.ravel())), shape=shape)
        return phi, raw

    def to_dict(self) -> dict:
        return {"lo": self.lo.tolist(), "step": self.step.tolist(), "shape": list(self.shape),
                "width": self.width.tolist(), "cutoff": float(self.cutoff), "taper": self.taper}

    @classmethod
    def from_dict(cls, d: dict) -> "KernelGrid":
        try:
            return cls(np.asarray(d["lo"], float), np.asarray(d["step"], float), tuple(d["shape"]),
                       np.asarray(d["width"], float), float(d["cutoff"]), str(d.get("taper", "c0")))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"kernel grid: missing or malformed entry ({exc})") from None


def make_grid(uv: ArrayLike, step: ArrayLike, width_factor: float = 1.0, cutoff: float = 3.0,
              margin: float = 1.0, max_kernels: int = 40_000) -> KernelGrid:
    """A kernel grid covering the data with spacing ``step`` and widths ``width_factor * step``.

    Parameters
    ----------
    uv : array_like, shape (N, 2)
        Data parameters.
    step : array_like, shape (2,) or scalar
        Spacing along u and v.
    width_factor : float
        sigma / spacing.
    cutoff : float
        Truncation radius in widths.
    margin : float
        Extra grid cells beyond the data's bounding box on every side.
    max_kernels : int
        Refuse grids larger than this (the spacing is too fine for the region).

    Raises
    ------
    ValueError
        On empty or non-finite data, non-positive spacing, or too many kernels.
    """
    x = np.asarray(uv, float)
    if x.ndim != 2 or x.shape[1] != 2 or len(x) == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"make_grid: need finite uv of shape (N, 2), N >= 1, got {x.shape}")
    st = np.broadcast_to(np.asarray(step, float), (2,)).copy()
    if not np.all(np.isfinite(st)) or np.any(st <= 0):
        raise ValueError(f"make_grid: kernel spacing must be positive, got {st}")
    if not width_factor > 0:
        raise ValueError(f"make_grid: width_factor must be positive, got {width_factor}")
    lo = x.min(axis=0) - margin * st
    hi = x.max(axis=0) + margin * st
    shape = np.maximum(np.ceil((hi - lo) / st).astype(int) + 1, 1)
    if int(shape.prod()) > max_kernels:
        raise ValueError(f"make_grid: {shape[0]} x {shape[1]} kernels exceed the limit {max_kernels}; use a coarser spacing")
    # Centre the grid on the data's bounding box.
    lo = 0.5 * (x.min(axis=0) + x.max(axis=0)) - 0.5 * (shape - 1) * st
    return KernelGrid(lo, st, (int(shape[0]), int(shape[1])), width_factor * st, cutoff)


@dataclass(frozen=True)
class KernelField:
    """A fitted scalar field S(u, v).

    Attributes
    ----------
    grid : KernelGrid
    weights : ndarray, shape (I * J,)
        Kernel weights (field units).
    method : str
        "lwr" or "ridge".
    smoothing : float
        The ridge smoothing length l (uv units); 0 for LWR.
    """

    grid: KernelGrid
    weights: Array
    method: str
    smoothing: float = 0.0

    def __post_init__(self) -> None:
        w = np.asarray(self.weights, float)
        if w.shape != (self.grid.size,) or not np.all(np.isfinite(w)):
            raise ValueError(f"KernelField: need {self.grid.size} finite weights, got shape {w.shape}")
        if self.method not in FIT_METHODS:
            raise ValueError(f"KernelField: unknown method {self.method!r} (one of {FIT_METHODS})")
        object.__setattr__(self, "weights", w)

    def __call__(self, uv: ArrayLike) -> Array:
        """Field values at uv (Q, 2) -> (Q,); NaN where no kernel reaches."""
        index, psi, _ = self.grid.basis(np.atleast_2d(np.asarray(uv, float)))
        total = psi.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.einsum("qk,qk->q", psi, self.weights[index]) / total

    def value_and_gradient(self, uv: ArrayLike) -> tuple[Array, Array]:
        """Values (Q,) and gradients d/d(u, v) (Q, 2) at uv (Q, 2)."""
        index, psi, dpsi = self.grid.basis(np.atleast_2d(np.asarray(uv, float)), derivatives=True)
        assert dpsi is not None
        w = self.weights[index]
        total = psi.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            value = np.einsum("qk,qk->q", psi, w) / total
            grad = (np.einsum("qkd,qk->qd", dpsi, w) - value[:, None] * dpsi.sum(axis=1)) / total[:, None]
        return value, grad

    def to_dict(self) -> dict:
        return {"grid": self.grid.to_dict(), "method": self.method, "smoothing": float(self.smoothing)}

    @classmethod
    def from_dict(cls, d: dict, weights: Array) -> "KernelField":
        try:
            return cls(KernelGrid.from_dict(d["grid"]), weights, str(d["method"]), float(d["smoothing"]))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"kernel field: missing or malformed entry ({exc})") from None


@dataclass(frozen=True)
class FitDesign:
    """The parts of a fit that depend only on the grid and the data positions, so that several
    fields over the same points (surface and force) share them.

    Attributes
    ----------
    grid : KernelGrid
    n : int
        Number of data points N.
    phi : scipy.sparse.csr_matrix, shape (N, G)
        Normalized basis at the data.
    raw : scipy.sparse.csr_matrix, shape (N, G)
        Unnormalized kernel values at the data.
    gram : scipy.sparse matrix, shape (G, G)
        phi^T phi / N.
    """

    grid: KernelGrid
    n: int
    phi: sp.csr_matrix
    raw: sp.csr_matrix
    gram: sp.spmatrix


def prepare_design(grid: KernelGrid, uv: ArrayLike) -> FitDesign:
    """Evaluate the basis at the data once (O(N) time and memory)."""
    x = np.asarray(uv, float)
    if x.ndim != 2 or x.shape[1] != 2 or len(x) == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"kernel fit: need finite uv of shape (N, 2), N >= 1, got {x.shape}")
    phi, raw = grid.design(x)
    return FitDesign(grid, len(x), phi, raw, (phi.T @ phi) / len(x))


def _design_for(grid: KernelGrid, uv: ArrayLike, design: FitDesign | None) -> FitDesign:
    if design is None:
        return prepare_design(grid, uv)
    if design.grid is not grid and design.grid != grid:
        raise ValueError("kernel fit: the prepared design belongs to another grid")
    if design.n != len(np.asarray(uv)):
        raise ValueError(f"kernel fit: the prepared design has {design.n} points, the data {len(np.asarray(uv))}")
    return design


def _check_data(uv: ArrayLike, z: ArrayLike) -> tuple[Array, Array]:
    x = np.asarray(uv, float)
    y = np.asarray(z, float).reshape(-1)
    if x.ndim != 2 or x.shape[1] != 2 or len(x) != len(y) or len(y) == 0:
        raise ValueError(f"kernel fit: need uv (N, 2) and z (N,) with N >= 1, got {x.shape}, {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("kernel fit: data contain NaN or inf")
    return x, y


def _lwr_weights(grid: KernelGrid, raw: sp.csr_matrix, z: Array) -> Array:
    mass = np.asarray(raw.sum(axis=0)).ravel()
    num = raw.T @ z
    has = mass > 1e-9
    w = np.empty(grid.size)
    w[has] = num[has] / mass[has]
    if not np.all(has):
        # Kernels without data: copy the nearest kernel with data (they lie outside the support,
        # this only keeps the field finite where such a kernel overlaps the support's edge).
        cen = grid.centres()
        _, nearest = cKDTree(cen[has]).query(cen[~has])
        w[~has] = w[has][nearest]
    return w


def fit_lwr(grid: KernelGrid, uv: ArrayLike, z: ArrayLike, design: FitDesign | None = None) -> KernelField:
    """The paper's locally weighted regression weights on ``grid`` for data (uv (N, 2), z (N,));
    ``design`` (:func:`prepare_design`) skips re-evaluating the basis."""
    x, y = _check_data(uv, z)
    d = _design_for(grid, x, design)
    return KernelField(grid, _lwr_weights(grid, d.raw, y), "lwr", 0.0)


def _second_differences(grid: KernelGrid) -> sp.csr_matrix:
    """Rows: d2/du2, sqrt(2) d2/dudv, d2/dv2 of the weight grid, per unit^2 of (u, v)."""
    ni, nj = grid.shape
    du, dv = grid.step

    def d2(n: int, h: float) -> sp.csr_matrix:
        if n < 3:
            return sp.csr_matrix((0, n))
        return sp.diags([np.ones(n - 2), -2 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2], shape=(n - 2, n)) / h**2

    def d1(n: int, h: float) -> sp.csr_matrix:
        if n < 2:
            return sp.csr_matrix((0, n))
        return sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n)) / h

    eye_i, eye_j = sp.identity(ni), sp.identity(nj)
    blocks = [sp.kron(d2(ni, du), eye_j), np.sqrt(2.0) * sp.kron(d1(ni, du), d1(nj, dv)), sp.kron(eye_i, d2(nj, dv))]
    return sp.vstack([b for b in blocks if b.shape[0] > 0]).tocsr()


def fit_ridge(grid: KernelGrid, uv: ArrayLike, z: ArrayLike, smoothing: float,
              design: FitDesign | None = None) -> KernelField:
    """Regularized least-squares weights on ``grid`` (see the module docstring).

    Parameters
    ----------
    grid : KernelGrid
    uv : array_like, shape (N, 2)
    z : array_like, shape (N,)
    smoothing : float
        Smoothing length l > 0 (uv units, metres by default): the curvature penalty weighs
        l^4 against the mean squared residual.
    design : FitDesign, optional
        The basis at the data (:func:`prepare_design`), shared between fields.

    Raises
    ------
    ValueError
        On bad data or a non-positive smoothing length.
    """
    x, y = _check_data(uv, z)
    if not (np.isfinite(smoothing) and smoothing > 0):
        raise ValueError(f"fit_ridge: smoothing length must be positive, got {smoothing}")
    d = _design_for(grid, x, design)
    phi, n, gram = d.phi, d.n, d.gram
    anchor = _lwr_weights(grid, d.raw, y)
    d2 = _second_differences(grid)
    penalty = (d2.T @ d2) * (smoothing**4 / grid.size)
    # A vanishing pull towards the LWR weights keeps the system definite in empty corners.
    lam0 = 1e-7 * float(gram.diagonal().mean())
    lhs = (gram + penalty + lam0 * sp.identity(grid.size)).tocsc()
    rhs = phi.T @ y / n + lam0 * anchor
    # Symmetric positive definite: a symmetric fill-reducing order and no pivoting.
    try:
        w = spla.splu(lhs, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True}).solve(rhs)
    except RuntimeError:
        raise ValueError("fit_ridge: the least-squares system is singular; use a larger smoothing length or coarser spacing") from None
    if not np.all(np.isfinite(w)):
        raise ValueError("fit_ridge: the least-squares system is singular; use a larger smoothing length or coarser spacing")
    return KernelField(grid, np.asarray(w, float), "ridge", float(smoothing))


def fit_field(method: str, grid: KernelGrid, uv: ArrayLike, z: ArrayLike, smoothing: float,
              design: FitDesign | None = None) -> KernelField:
    """Dispatch to :func:`fit_lwr` or :func:`fit_ridge` by name."""
    if method == "lwr":
        return fit_lwr(grid, uv, z, design)
    if method == "ridge":
        return fit_ridge(grid, uv, z, smoothing, design)
    raise ValueError(f"unknown fit method {method!r}; choose one of {', '.join(FIT_METHODS)}")
