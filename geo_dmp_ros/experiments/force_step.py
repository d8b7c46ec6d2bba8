"""How sharply an encoded force field keeps a step in the demonstrated force (issue: coated parts).

Over the coated part the craftsman presses 20 N on the thick paint and 12 N on the thin paint,
so the force he demonstrates steps where the paint does. A kernel field blurs such a step over
about its kernel width; a grind that starts to press hard 30 mm before the thick paint wears the
thin paint's putty. This measures, along lines across the step inside the demonstrated support:

- the 10-90 % transition width: a logistic step plus a linear trend, fitted by least squares to
  the field within ``3 far`` of the step, has its 10-90 % rise over 2 ln 9 = 4.39 of its width
  (level crossings would count the craftsman's own overshoot and pass-to-pass variation near
  the step as blur);
- the error further than ``far`` from the step, against the design force (what the craftsman
  meant) and against the demonstrated force itself (what he did, smoothed along each pass over
  a few millimetres to drop the grinding ripple): the second is the fit's own error.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from ..core.demonstration import Demonstration
from ..core.parts import FreeFormPart
from ..core.surface_model import SurfaceModel, pressing_mask

Array = NDArray[np.float64]


@dataclass(frozen=True)
class StepProfile:
    """The field along one line across the step.

    Attributes
    ----------
    across : float
        Local x of the line (the step runs along x at local y = 0), m.
    width : float
        10-90 % transition width, m (nan when the line does not reach 20 mm on both sides).
    low, high : float
        The field's levels either side, N.
    """

    across: float
    width: float
    low: float
    high: float


@dataclass(frozen=True)
class StepReport:
    """Step sharpness and errors away from the step (SI units).

    Attributes
    ----------
    profiles : list of StepProfile
    width_max, width_median : float
        Over the profiles with a width, m.
    design_error_max, design_error_rms : float
        |field - design force| further than ``far`` from the step, over the support, N.
    fit_error_max, fit_error_rms : float
        |field - smoothed demonstrated force| at the demonstration points further than ``far``
        from the step, N.
    far : float
        m.
    """

    profiles: list[StepProfile]
    width_max: float
    width_median: float
    design_error_max: float
    design_error_rms: float
    fit_error_max: float
    fit_error_rms: float
    far: float

    def to_dict(self) -> dict:
        d = asdict(self)
        d["profiles"] = [asdict(p) for p in self.profiles]
        return d


def _logistic_step(y: Array, low: float, high: float, y0: float, w: float, slope: float) -> Array:
    return low + (high - low) / (1.0 + np.exp(-(y - y0) / w)) + slope * y


def _fit_step(y: Array, f: Array, scale: float) -> tuple[float, float, float]:
    """(10-90 % width m, low N, high N) of the logistic step fitted to f(y); nan if it fails."""
    from scipy.optimize import curve_fit

    lo, hi = float(np.median(f[y < 0])), float(np.median(f[y > 0]))
    try:
        (a, b, _, w, _), _ = curve_fit(_logistic_step, y, f, p0=(lo, hi, 0.0, 0.1 * scale, 0.0),
                                      bounds=([-np.inf, -np.inf, -scale, 1e-5, -np.inf], [np.inf, np.inf, scale, scale, np.inf]))
    except (RuntimeError, ValueError):
        return float("nan"), lo, hi
    return float(2.0 * np.log(9.0) * w), float(a), float(b)


def _smoothed(p: Array, fn: Array, length: float) -> Array:
    """Force ``fn`` along the path ``p`` averaged over ``length`` of it (m)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    c = np.concatenate([[0.0], np.cumsum(fn)])
    lo = np.searchsorted(s, s - 0.5 * length, side="left")
    hi = np.searchsorted(s, s + 0.5 * length, side="right")
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def measure_step(model: SurfaceModel, part: FreeFormPart, demos: Sequence[Demonstration],
                 far: float = 0.02, spacing: float = 0.01, smooth: float = 0.005) -> StepReport:
    """Measure the encoded force field's step at the coated part's paint boundary (local y = 0).

    Parameters
    ----------
    model : SurfaceModel
    part : FreeFormPart
        The part the demonstrations were made on (world <-> local coordinates, design force).
    demos : sequence of Demonstration
        The demonstrations the model was encoded from (for the fit error).
    far : float
        Errors are measured further than this from the step, m.
    spacing : float
        Distance between the lines across the step, m.
    smooth : float
        Path length over which the demonstrated force is averaged for the fit error, m.

    Returns
    -------
    StepReport
    """
    xc, yc, _ = part.center
    hx, hy = part.half_size
    ly = np.arange(-hy, hy + 1e-9, 0.0005)
    profiles: list[StepProfile] = []
    design_err: list[Array] = []
    for lx in np.arange(-hx, hx + 1e-9, spacing):
        pts = part.point(np.full_like(ly, xc + lx), yc + ly)
        uv = model.frame.to_uvh(pts)[0]
        inside = model.support.contains(uv)
        if inside.sum() < 20:
            continue
        y, f = ly[inside], model.query(uv[inside], check=False)[2]
        away = np.abs(y) > far
        design_err.append(np.abs(f - part.force(xc + lx, yc + y))[away])
        near = np.abs(y) <= 3 * far
        if (y[near] < -far).sum() < 5 or (y[near] > far).sum() < 5:
            continue  # the line does not reach across the step inside the support
        profiles.append(StepProfile(float(lx), *_fit_step(y[near], f[near], 3 * far)))
    if not profiles:
        raise ValueError("no line across the paint boundary lies in the demonstrated support")
    fit_err = []
    for d in demos:
        # The press-on and release ramps are not fitted (surface_model.pressing_mask).
        pressing = pressing_mask(d.fn, np.zeros(len(d.fn), int))
        p, fn = d.p[pressing], _smoothed(d.p[pressing], d.fn[pressing], smooth)
        away = np.abs(p[:, 1] - yc) > far
        uv = model.frame.to_uvh(p[away])[0]
        ok = model.support.contains(uv)
        fit_err.append(np.abs(model.query(uv[ok], check=False)[2] - fn[away][ok]))
    widths = np.array([p.width for p in profiles if np.isfinite(p.width)])
    de = np.concatenate(design_err) if design_err else np.zeros(0)
    fe = np.concatenate(fit_err) if fit_err else np.zeros(0)

    def stats(e: Array) -> tuple[float, float]:
        return (float(e.max()), float(np.sqrt(np.mean(e ** 2)))) if len(e) else (float("nan"), float("nan"))

    return StepReport(
        profiles, float(widths.max()) if len(widths) else float("nan"),
        float(np.median(widths)) if len(widths) else float("nan"), *stats(de), *stats(fe), far,
    )
