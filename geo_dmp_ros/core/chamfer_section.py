"""The chamfer a pen grind cuts into the sharp edge of the C-shaped plate, section by section (ROS-free).

The model (docs/chamfer_quality.md):

- **Stock**: the plate's outer top edge *unchamfered*: the sharp 90-degree corner at radius
  ``radius + chamfer/2`` and height ``z_edge + chamfer/2`` (:class:`~geo_dmp_ros.core.parts.ChamferPart`),
  so the grind makes the chamfer, as in the paper.
- **Stations**: cross-sections of the edge at angles ``phi_k`` along the C (the half-plane of
  the radial direction and z), evenly over the pass and away from its ends
  (:func:`station_angles`). In a section, ``u`` runs along the design chamfer face (from the
  top face towards the side face) and ``w`` along its outward normal, both from the sharp
  corner: the stock is ``w <= -|u|``, the design chamfer the line ``w = -chamfer/sqrt(2)``.
- **Cutter** (:class:`BurrCutter`): the pen's burr as a ball-nosed cone about the tool's z
  axis, the 3 mm ball at the TCP (URDF ``tool_pen``), half-angle 60 degrees, so that the
  craftsman's lean (30 degrees from the chamfer normal about the feed) lays its flank on the
  45-degree face. A ball alone cuts the same whatever the tool's orientation; the cone's flank
  turns with the tool axis, so the chamfer angle follows the tool's tilt about the feed. The
  flank is taken as a straight cutting edge through the contact point on either side of it
  (:attr:`BurrCutter.flank_half_length`): the craftsman holds the tip at mid-face, where a real
  countersink's flank would end at the ball (see the docs).
- **Sweep**: each tool sample is a silhouette of the cutter in the section (the cone projected
  along the edge's tangent, offset by the ball's radius): a line, the flank, below which
  material remains. A sample at arc distance ``s`` from the section cuts the section
  ``r - sqrt(r^2 - s^2)`` less deep (the ball's sagitta). Samples within
  :data:`DEFAULT_WINDOW` of the section and pressing with at least the contact threshold cut;
  the section's profile is the stock clipped by all their flanks (a lower envelope).
- **Depth**: the executed TCP itself (the geometric envelope): the simulated plate is stiff
  (tens of micrometres of penetration), so the executed TCP is where the burr rode on the
  face; no Preston coefficient fits a carbide burr on aluminium.
- **Fit** (:func:`fit_chamfer`): a total-least-squares line through the cut part of the
  profile is the chamfer face: its angle from the top face (45 degrees = design) and its length
  between the top and the side faces (the chamfer width; ``sqrt(2) chamfer`` = design).

Frames and units: world frame, metres, radians inside; degrees and millimetres only in reports.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quaternion as quat
from .parts import CHAMFER_PART, CHAMFER_TILT_DEG, ChamferPart
from .removal import DEFAULT_CONTACT_N, PEN, tool_axes

Array = NDArray[np.float64]

#: The craftsman's lean of the pen about the feed on the chamfer, degrees (mirrors
#: The craftsman's lean of the pen about the feed on the chamfer, degrees (core.parts).
DESIGN_TILT_DEG = CHAMFER_TILT_DEG
#: Samples whose ball centre is within this arc distance of a section cut it, m.
DEFAULT_WINDOW = 0.001
#: Default number of stations (the paper scanned ten).
DEFAULT_STATIONS = 12
#: Stations keep this far from each end of the C, degrees of arc (the press and release).
DEFAULT_END_MARGIN_DEG = 15.0
#: Grid step of a section's profile along the face, m.
DEFAULT_GRID = 5e-6
#: Half extent of a section's grid along the face, m.
SECTION_HALF_SPAN = 0.008
#: A grid point counts as cut when the profile is this far below the stock, m.
CUT_TOL = 1e-6


@dataclass(frozen=True)
class BurrCutter:
    """The pen's burr: a cone of half-angle ``half_angle_deg`` about the tool's z axis, its nose a
    ball of radius ``nose_radius`` whose tip is the TCP.

    Attributes
    ----------
    nose_radius : float
        Ball radius, m (the URDF's 3 mm; :data:`~geo_dmp_ros.core.removal.PEN` ``tip_radius``).
    half_angle_deg : float
        Cone half-angle, degrees: ``90 - |lean|`` lays the flank on the face when the tool leans
        ``lean`` from the face normal about the feed (60 for the craftsman's 30).
    flank_half_length : float
        The flank cuts this far on either side of the contact point, m.
    """

    nose_radius: float = PEN.tip_radius
    half_angle_deg: float = 90.0 - abs(DESIGN_TILT_DEG)
    flank_half_length: float = 0.006

    def __post_init__(self) -> None:
        if not (np.isfinite(self.nose_radius) and self.nose_radius > 0):
            raise ValueError(f"BurrCutter.nose_radius must be > 0 m, got {self.nose_radius}")
        if not (np.isfinite(self.half_angle_deg) and 0 < self.half_angle_deg < 90):
            raise ValueError(f"BurrCutter.half_angle_deg must be in (0, 90), got {self.half_angle_deg}")
        if not (np.isfinite(self.flank_half_length) and self.flank_half_length > 0):
            raise ValueError(f"BurrCutter.flank_half_length must be > 0 m, got {self.flank_half_length}")


#: The cell's deburring pen.
PEN_BURR = BurrCutter()


@dataclass(frozen=True)
class Section:
    """One station's cross-section after the grind.

    Attributes
    ----------
    phi : float
        Station angle on the C, rad.
    u : ndarray, shape (M,)
        Grid along the design face from the sharp corner, m.
    stock : ndarray, shape (M,)
        The sharp edge, ``w = -|u|``, m.
    profile : ndarray, shape (M,)
        The section after the grind (``<= stock``), m.
    cutters : int
        Tool samples that cut this section.
    force : float
        Mean normal force of those samples, N (nan if none).
    """

    phi: float
    u: Array
    stock: Array
    profile: Array
    cutters: int
    force: float

    @property
    def cut(self) -> NDArray[np.bool_]:
        """Grid points where material was removed, shape (M,)."""
        return self.profile < self.stock - CUT_TOL


@dataclass(frozen=True)
class ChamferFit:
    """The chamfer face fitted to a section.

    Attributes
    ----------
    phi : float
        Station angle, rad.
    angle_deg : float
        Angle of the face from the top face, degrees (45 = design; larger = steeper).
    width : float
        Length of the face between the top and the side faces, m.
    depth : float
        Distance of the face from the sharp corner, m (``width / sqrt(2)`` at 45 degrees).
    rms : float
        RMS distance of the cut profile from the face, m.
    points : int
        Grid points in the fit.
    cutters : int
        Tool samples that cut the section.
    force : float
        Their mean normal force, N.
    """

    phi: float
    angle_deg: float
    width: float
    depth: float
    rms: float
    points: int
    cutters: int
    force: float


def station_angles(part: ChamferPart = CHAMFER_PART, n: int = DEFAULT_STATIONS,
                   end_margin_deg: float = DEFAULT_END_MARGIN_DEG) -> Array:
    """``n`` station angles (rad) evenly over the C, ``end_margin_deg`` short of each end, shape (n,).

    Raises
    ------
    ValueError
        If ``n < 1`` or the margins leave no span.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"stations: expected an integer >= 1, got {n}")
    margin = np.deg2rad(end_margin_deg)
    if not (np.isfinite(margin) and 0 <= margin < part.sweep / 2):
        raise ValueError(f"end_margin_deg must be in [0, {np.rad2deg(part.sweep) / 2:g}), got {end_margin_deg}")
    a, b = part.phi_start + margin, part.phi_end() - margin
    return np.array([0.5 * (a + b)]) if n == 1 else np.linspace(a, b, int(n))


def sharp_corner(part: ChamferPart = CHAMFER_PART) -> tuple[float, float]:
    """(radius, height) of the unchamfered edge, m."""
    return part.radius + 0.5 * part.chamfer, part.z_edge + 0.5 * part.chamfer


def _phi_on_c(part: ChamferPart, x: Array, y: Array) -> Array:
    a = np.arctan2(y - part.center[1], x - part.center[0])
    return part.phi_start + np.mod(a - part.phi_start, 2 * np.pi)


@dataclass(frozen=True)
class _Flanks:
    """Per sample: its angle on the C, its ball centre's radius, the contact point (u, w) of its
    flank and the flank's slope dw/du and normal (nu_u, nu_w) in the section (nan: no flank)."""

    phi: Array
    rho: Array
    u: Array
    w: Array
    slope: Array
    nu_u: Array
    nu_w: Array
    force: Array


def _flanks(part: ChamferPart, cutter: BurrCutter, p: Array, axis: Array, fn: Array) -> _Flanks:
    r = cutter.nose_radius
    c = p - r * axis
    phi = _phi_on_c(part, c[:, 0], c[:, 1])
    er = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    et = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=1)
    rho = np.hypot(c[:, 0] - part.center[0], c[:, 1] - part.center[1])
    r0, z0 = sharp_corner(part)
    dr, dz = rho - r0, c[:, 2] - z0
    cu, cw = (dr - dz) / np.sqrt(2.0), (dr + dz) / np.sqrt(2.0)
    b = -axis  # backwards, towards the spindle
    br, bt, bz = np.sum(b * er, axis=1), np.sum(b * et, axis=1), b[:, 2]
    beta = np.arcsin(np.clip(np.abs(bt), 0.0, 1.0))
    theta_b = np.arctan2(br + bz, br - bz)  # the projected axis in (u, w)
    al = np.deg2rad(cutter.half_angle_deg)
    # Silhouette half-angle of a cone whose axis leaves the section by beta.
    den = np.cos(al) ** 2 * np.cos(beta) ** 2 - np.sin(al) ** 2 * np.sin(beta) ** 2
    ok = den > 1e-9
    alp = np.arctan(np.sin(al) / np.sqrt(np.where(ok, den, 1.0)))
    cand = np.stack([theta_b + alp, theta_b - alp], axis=1)
    pick = np.argmin(np.abs(np.sin(cand)), axis=1)  # the flank nearest the face's direction
    th = cand[np.arange(len(cand)), pick]
    eu, ew = np.cos(th), np.sin(th)
    flip = eu < 0
    eu, ew = np.where(flip, -eu, eu), np.where(flip, -ew, ew)
    ok &= eu > 1e-6
    nu_u, nu_w = ew, -eu  # the normal into the material (w < 0)
    nan = np.where(ok, 1.0, np.nan)
    return _Flanks(phi, rho, (cu + r * nu_u) * nan, (cw + r * nu_w) * nan, ew / np.where(ok, eu, 1.0) * nan,
                   nu_u, nu_w, np.asarray(fn, float))


def _check_samples(p: ArrayLike, axis: ArrayLike, fn: ArrayLike) -> tuple[Array, Array, Array]:
    p = np.asarray(p, float)
    n = len(p)
    fn = np.asarray(fn, float).reshape(-1)
    if p.ndim != 2 or p.shape[1] != 3 or fn.shape != (n,):
        raise ValueError(f"expected p (N, 3) and fn (N,), got p {p.shape}, fn {fn.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(fn))):
        raise ValueError("p and fn must be finite")
    return p, tool_axes(axis, n, "axis"), fn


def cut_sections(p: ArrayLike, axis: ArrayLike, fn: ArrayLike, phis: ArrayLike,
                 part: ChamferPart = CHAMFER_PART, cutter: BurrCutter = PEN_BURR,
                 contact_n: float = DEFAULT_CONTACT_N, window: float = DEFAULT_WINDOW,
                 grid: float = DEFAULT_GRID) -> list[Section]:
    """Sweep the burr of every tool sample through the sections at ``phis``.

    Parameters
    ----------
    p : array_like, shape (N, 3)
        TCP positions, world, m.
    axis : array_like, shape (N, 3) or (N, 4)
        Tool z axes (into the part) or tool orientations (wxyz).
    fn : array_like, shape (N,)
        Normal force, N; samples below ``contact_n`` do not cut.
    phis : array_like, shape (K,)
        Station angles, rad.
    part, cutter : ChamferPart, BurrCutter
    contact_n : float
        Contact threshold, N.
    window : float
        Samples whose ball centre is within this arc distance of a section cut it, m (at most
        the ball's radius).
    grid : float
        Grid step along the face, m.

    Returns
    -------
    list of Section
        One per station, in the order of ``phis``.

    Raises
    ------
    ValueError
        On bad shapes or values.
    """
    p, a, fn = _check_samples(p, axis, fn)
    phis = np.atleast_1d(np.asarray(phis, float))
    r = cutter.nose_radius
    if not (np.isfinite(window) and 0 < window <= r):
        raise ValueError(f"window must be in (0, {r * 1e3:g}] mm, got {window * 1e3:g} mm")
    if not (np.isfinite(grid) and 0 < grid <= 1e-4):
        raise ValueError(f"grid must be in (0, 0.1] mm, got {grid * 1e3:g} mm")
    if not np.isfinite(contact_n):
        raise ValueError(f"contact_n must be finite, got {contact_n}")
    fl = _flanks(part, cutter, p, a, fn)
    use = (fl.force >= contact_n) & np.isfinite(fl.u)
    m = int(np.ceil(SECTION_HALF_SPAN / grid))
    u = np.arange(-m, m + 1) * grid
    stock = -np.abs(u)
    out = []
    for phi in phis:
        dphi = np.mod(fl.phi - phi + np.pi, 2 * np.pi) - np.pi
        s = fl.rho * dphi
        near = np.flatnonzero(use & (np.abs(s) <= window))
        profile = stock.copy()
        if len(near):
            sag = r - np.sqrt(r**2 - s[near] ** 2)  # the ball's section is smaller off its centre
            u0 = fl.u[near] - sag * fl.nu_u[near]
            w0 = fl.w[near] - sag * fl.nu_w[near]
            du = u[None, :] - u0[:, None]
            reach = cutter.flank_half_length
            lines = w0[:, None] + fl.slope[near, None] * du
            lines = np.where(np.abs(du) * np.sqrt(1.0 + fl.slope[near, None] ** 2) <= reach, lines, np.inf)
            profile = np.minimum(stock, lines.min(axis=0))
        force = float(np.mean(fl.force[near])) if len(near) else float("nan")
        out.append(Section(float(phi), u, stock, profile, int(len(near)), force))
    return out


def fit_chamfer(section: Section, min_points: int = 20) -> ChamferFit | None:
    """The chamfer face of a section: a total-least-squares line through its cut profile.

    Returns
    -------
    ChamferFit or None
        None when the section is not cut (fewer than ``min_points`` cut grid points) or the
        fitted face does not meet both the top and the side faces.
    """
    cut = section.cut
    if np.count_nonzero(cut) < min_points:
        return None
    # The largest contiguous run of cut points (a chamfer is one face).
    idx = np.flatnonzero(cut)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    run = max(runs, key=len)
    if len(run) < min_points:
        return None
    uu, ww = section.u[run], section.profile[run]
    mu, mw = uu.mean(), ww.mean()
    _, _, vt = np.linalg.svd(np.stack([uu - mu, ww - mw], axis=1), full_matrices=False)
    du, dw = vt[0]
    if abs(du) < 1e-9:
        return None
    slope = dw / du
    if not abs(slope) < 1.0:
        return None
    icpt = mw - slope * mu  # w = icpt + slope u
    if not icpt < 0:
        return None
    u_top, u_side = icpt / (1.0 - slope), -icpt / (1.0 + slope)  # on w = u and on w = -u
    width = float(np.hypot(u_side - u_top, -u_side - u_top))
    depth = float(-icpt / np.sqrt(1.0 + slope**2))
    nrm = np.array([-dw, du])
    rms = float(np.sqrt(np.mean(((uu - mu) * nrm[0] + (ww - mw) * nrm[1]) ** 2)))
    angle = float(45.0 - np.rad2deg(np.arctan(slope)))
    return ChamferFit(section.phi, angle, width, depth, rms, int(len(run)), section.cutters, section.force)


def design_poses(phi: ArrayLike, part: ChamferPart = CHAMFER_PART, depth: float = 0.0,
                 tilt_deg: float = DESIGN_TILT_DEG, cutter: BurrCutter = PEN_BURR) -> tuple[Array, Array]:
    """TCP positions and tool axes of the pen riding the design chamfer at angles ``phi``, its
    ball pressed ``depth`` (m) into the face, leaned ``tilt_deg`` about the feed.

    The ball's centre is on the face normal through the chamfer's centre line, ``nose_radius -
    depth`` from the face; the TCP is the ball's tip. At :data:`DESIGN_TILT_DEG` the flank lies
    along the face: the model cuts the design chamfer ``depth`` deeper. Returns
    (p (N, 3), axis (N, 3)).
    """
    phi = np.atleast_1d(np.asarray(phi, float))
    z = quat.rotate(part.design_orientation(phi, tilt_deg), np.array([0.0, 0.0, 1.0]))
    c = part.edge_point(phi) + (cutter.nose_radius - depth) * part.chamfer_normal(phi)
    return c + cutter.nose_radius * z, z


def design_width(part: ChamferPart = CHAMFER_PART) -> float:
    """Width of the design chamfer (its face's length in a section), m."""
    return float(np.sqrt(2.0) * part.chamfer)


__all__ = [
    "BurrCutter", "ChamferFit", "DEFAULT_END_MARGIN_DEG", "DEFAULT_GRID", "DEFAULT_STATIONS", "DEFAULT_WINDOW",
    "DESIGN_TILT_DEG", "PEN_BURR", "Section", "cut_sections", "design_poses", "design_width", "fit_chamfer",
    "sharp_corner", "station_angles",
]
