"""Material removal by Preston's law over a height map of a coated part's layers (ROS-free).

Preston's law: at a point of the contact patch the surface recedes along its normal at
``dh/dt = k_p p v_rel``, with ``p`` the contact pressure (Pa), ``v_rel`` the speed of the
abrasive relative to the part (m/s) and ``k_p`` the Preston coefficient (1/Pa = m^2/N).
Integrated over a grind, a cell of the part loses ``h = k_p v_rel \\int p dt``; the removed
volume rate of the whole patch is ``k_p v_rel F``, whatever the pressure's distribution.

- :class:`ToolFootprint`: the pressure over the contact patch of a tool (Hertzian by default:
  the disc's crowned pad and the pen's ball burr both press like a sphere on the part) and the
  relative speed of its abrasive; :data:`DISC` and :data:`PEN` are the cell's two tools.
- :class:`HeightMap`: a regular grid over the part's local (x, y) holding the initial thickness
  of every layer (paint over putty, from :class:`~geo_dmp_ros.core.coating.Coating`) and the
  depth ground off each cell so far; the remaining thickness and the depth into each layer
  follow (top layer first, spilling into the next one where a layer is gone, then into the
  part itself).
- :func:`preston_removal`: grind a time series of tool samples (time, TCP position, tool axis,
  normal force) into a height map.
- :func:`calibrate_kp`, :data:`KP_DEFAULT`: the Preston coefficient calibrated on the
  craftsman's demonstration (no published value fits paint or putty under these tools).

Frames and units: world frame, metres, seconds, newtons, pascals. The tool's z axis points
into the part (the pressing direction); the TCP is the tool's tip on its axis, which touches
the part when the axis is along the surface's inward normal. See ``docs/removal.md``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quaternion as quat
from .coating import FORCE_AT_0, FORCE_PER_MM, LAYERS
from .parts import FREEFORM_PARTS, FreeFormPart

Array = NDArray[np.float64]

#: Pressure distributions a footprint can have.
DISTRIBUTIONS = ("hertz", "uniform")
#: A layer counts as gone (cut through) within this much of its thickness, m.
GONE_TOL = 1e-6
#: Default cell size of a height map, m: fine against the disc's 15 mm patch radius, and the pen's 1 mm.
DEFAULT_CELL = 0.0005
#: Default contact threshold: samples pressing with less than this are in the air, N.
DEFAULT_CONTACT_N = 3.0
#: Footprints are stamped in chunks of this many, to bound the memory of the vectorised stamp.
_CHUNK = 256


@dataclass(frozen=True)
class ToolFootprint:
    """The contact patch of a tool and the speed of its abrasive.

    The patch is a disc of radius ``a(F) = patch_radius * (F / ref_force) ** radius_exponent``
    about the contact point, on the part's tangent plane. The pressure over it integrates to
    the normal force ``F``:

    - ``"hertz"``: ``p(r) = p0 sqrt(1 - r^2/a^2)``, ``p0 = 3 F / (2 pi a^2)``: a sphere pressed
      elastically on a (locally) flat part; ``radius_exponent = 1/3`` is Hertz's ``a ~ F^(1/3)``.
    - ``"uniform"``: ``p = F / (pi a^2)``: a flat pad.

    The relative speed is uniform over the patch, ``v_rel = 2 pi (rpm / 60) speed_radius``; the
    feed (15-30 mm/s) is below 1 % of it and is neglected.

    Attributes
    ----------
    name : str
    patch_radius : float
        Patch radius ``a`` at ``ref_force``, m.
    ref_force : float
        Force at which the patch has radius ``patch_radius``, N.
    radius_exponent : float
        ``a ~ F ** radius_exponent``: 1/3 (Hertz) or 0 (a fixed patch).
    tip_radius : float
        Radius of the sphere the tool touches the part like, m: a tilted tool touches where the
        surface normal passes through the sphere's centre, ``tip_radius`` behind the TCP.
    rpm : float
        Spindle speed, revolutions per minute.
    speed_radius : float
        Radius of the circle the abrasive describes at the patch, m (the orbit of a random
        orbital pad; the burr's radius for the pen).
    distribution : str
        One of :data:`DISTRIBUTIONS`.
    """

    name: str
    patch_radius: float
    ref_force: float
    radius_exponent: float
    tip_radius: float
    rpm: float
    speed_radius: float
    distribution: str = "hertz"

    def __post_init__(self) -> None:
        for name in ("patch_radius", "ref_force", "rpm", "speed_radius"):
            val = float(getattr(self, name))
            if not (np.isfinite(val) and val > 0):
                raise ValueError(f"ToolFootprint.{name} must be > 0, got {val}")
        if not (np.isfinite(self.tip_radius) and self.tip_radius >= 0):
            raise ValueError(f"ToolFootprint.tip_radius must be >= 0 m, got {self.tip_radius}")
        if not 0 <= self.radius_exponent <= 1:
            raise ValueError(f"ToolFootprint.radius_exponent must be in [0, 1], got {self.radius_exponent}")
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(f"ToolFootprint.distribution must be one of {DISTRIBUTIONS}, got {self.distribution!r}")

    @property
    def speed(self) -> float:
        """Relative speed of the abrasive over the patch, m/s."""
        return 2.0 * np.pi * self.rpm / 60.0 * self.speed_radius

    def radius(self, force: ArrayLike) -> Array:
        """Patch radius ``a`` (m) at normal force ``force`` (N, > 0), same shape."""
        f = np.maximum(np.asarray(force, float), 1e-9)
        return self.patch_radius * (f / self.ref_force) ** self.radius_exponent

    def shape(self, rho: ArrayLike) -> Array:
        """Unnormalised pressure at relative radius ``rho = r / a``; 0 outside the patch."""
        rho = np.asarray(rho, float)
        inside = rho < 1.0
        if self.distribution == "uniform":
            return inside.astype(float)
        return np.where(inside, np.sqrt(np.clip(1.0 - rho**2, 0.0, 1.0)), 0.0)

    def peak_pressure(self, force: ArrayLike) -> Array:
        """Pressure at the patch's centre, Pa: ``3F/(2 pi a^2)`` (Hertz) or ``F/(pi a^2)``."""
        f = np.asarray(force, float)
        a = self.radius(f)
        return (1.5 if self.distribution == "hertz" else 1.0) * f / (np.pi * a**2)

    def pressure(self, r: ArrayLike, force: ArrayLike) -> Array:
        """Pressure (Pa) at distance ``r`` (m) from the patch's centre under force ``force`` (N)."""
        return self.peak_pressure(force) * self.shape(np.asarray(r, float) / self.radius(force))

    def line_integral(self, force: float) -> float:
        """``\\int p dx`` along a line through the patch's centre, N/m: ``3F/(4a)`` (Hertz),
        ``2F/(pi a)`` (uniform). A straight pass at feed ``v_f`` removes ``k_p v_rel`` times
        this over ``v_f`` on its centre line."""
        a = float(self.radius(force))
        return 0.75 * force / a if self.distribution == "hertz" else 2.0 * force / (np.pi * a)


#: The disc grinder (URDF ``tool_disc``): a pneumatic random orbital sander, 10 000 rpm on a
#: 5 mm orbit (2.5 mm eccentricity): every point of its pad circles at 2.6 m/s, so the patch
#: cuts at its centre too (a disc only spinning about its axis would not: the crowned pad
#: touches on the axis). The simulation's contact is a 20 mm sphere (the crown); the real pad
#: is an 80 mm foam-backed disc that wraps the part: its patch is taken as 15 mm in radius at
#: the craftsman's 20 N (Hertz on the crown with a soft interface pad, E* ~ 0.09 MPa), the
#: 30 mm track the coverage planner's step-over is checked against.
DISC = ToolFootprint("disc", patch_radius=0.015, ref_force=20.0, radius_exponent=1.0 / 3.0,
                     tip_radius=0.020, rpm=10000.0, speed_radius=0.0025)
#: The deburring pen (URDF ``tool_pen``): a 3 mm ball burr at 25 000 rpm cutting with its side
#: (7.9 m/s); its cutting patch is taken as 1 mm in radius at the chamfer's 12 N.
PEN = ToolFootprint("pen", patch_radius=0.001, ref_force=12.0, radius_exponent=1.0 / 3.0,
                    tip_radius=0.003, rpm=25000.0, speed_radius=0.003)
FOOTPRINTS: dict[str, ToolFootprint] = {"disc": DISC, "pen": PEN}


def get_footprint(name: str) -> ToolFootprint:
    """The footprint of the tool called ``name`` (one of :data:`FOOTPRINTS`)."""
    try:
        return FOOTPRINTS[name]
    except KeyError:
        raise ValueError(f"unknown tool {name!r}; tools: {', '.join(FOOTPRINTS)}") from None


# ----------------------------------------------------------------------------------------------
# Calibration of k_p
# ----------------------------------------------------------------------------------------------
#: The thick paint of the coated part (coating.PAPER_PAINT_MAP, left half), m.
CRAFTSMAN_PAINT = 0.002
#: The craftsman's force over it (coating.craftsman_force at 2 mm), N.
CRAFTSMAN_FORCE = FORCE_AT_0 + FORCE_PER_MM * 1000.0 * CRAFTSMAN_PAINT
#: His mean feed: the middle of craftsman.CELL_STYLE.feed_speed (18-26 mm/s), m/s.
CRAFTSMAN_FEED = 0.022
#: Passes he made over any one point: his raster lines over the coated part (7, 29 mm apart)
#: are about the disc's track apart (30 mm wide), so every point saw about one.
CRAFTSMAN_PASSES = 1


def calibrate_kp(paint: float = CRAFTSMAN_PAINT, force: float = CRAFTSMAN_FORCE, feed: float = CRAFTSMAN_FEED,
                 passes: int = CRAFTSMAN_PASSES, footprint: ToolFootprint = DISC) -> float:
    """The Preston coefficient (1/Pa) with which ``passes`` straight passes at ``force`` (N) and
    ``feed`` (m/s) take exactly ``paint`` (m) off on the centre line of their track.

    The assumption: the craftsman's demonstration took the thick paint off without cutting into
    the putty; the least it can have done is reach the putty on the centre line of his track,
    the most, not go beyond it. On a straight pass the centre line sees
    ``k_p v_rel \\int p dx / feed`` (:meth:`ToolFootprint.line_integral`), so
    ``k_p = paint feed / (passes v_rel \\int p dx)``.
    """
    for name, val in (("paint", paint), ("force", force), ("feed", feed), ("passes", passes)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"calibrate_kp: {name} must be > 0, got {val}")
    return float(paint * feed / (passes * footprint.speed * footprint.line_integral(force)))


#: k_p calibrated on the craftsman (:func:`calibrate_kp` with its defaults), 1/Pa (m^2/N).
KP_DEFAULT = calibrate_kp()


# ----------------------------------------------------------------------------------------------
# Height map
# ----------------------------------------------------------------------------------------------
def _parts_with_layers() -> list[str]:
    return [n for n, p in FREEFORM_PARTS.items() if p.coating is not None]


@dataclass
class HeightMap:
    """Per-cell layer thicknesses over a coated part and the depth ground off so far.

    Cells are ``cell`` square over the part's local (x, y) (relative to its centre); the
    thickness and depth of a cell are along the surface normal at its centre, the surface being
    the top of the paint (:meth:`FreeFormPart.height`).

    Attributes
    ----------
    part : FreeFormPart
        A part with a coating.
    x : ndarray, shape (nx,)
        Local x of the cell centres, m.
    y : ndarray, shape (ny,)
        Local y of the cell centres, m.
    initial : ndarray, shape (ny, nx, L)
        Thickness of every layer before grinding, m, top first (``layer_names``).
    area : ndarray, shape (ny, nx)
        Surface area of every cell (its plan area over the cosine of the slope), m^2.
    removed : ndarray, shape (ny, nx)
        Depth ground off every cell, m (through the layers, then into the part).
    layer_names : tuple of str
        The layers, top first.
    """

    part: FreeFormPart
    x: Array
    y: Array
    initial: Array
    area: Array
    removed: Array = field(default_factory=lambda: np.zeros((0, 0)))
    layer_names: tuple[str, ...] = LAYERS

    @classmethod
    def from_part(cls, part: FreeFormPart, cell: float = DEFAULT_CELL) -> "HeightMap":
        """A map over the part's demonstrable rectangle, nothing removed.

        Raises
        ------
        ValueError
            If the part has no coating (no layers) or the cell size is not in (0, 10 mm].
        """
        if part.coating is None:
            coated = _parts_with_layers()
            hint = f"; use {' or '.join(repr(n) for n in coated)}" if coated else ""
            raise ValueError(f"part {part.name!r} has no layers{hint}")
        if not (np.isfinite(cell) and 0 < cell <= 0.01):
            raise ValueError(f"cell size must be in (0, 10] mm, got {cell * 1000:g} mm")
        hx, hy = part.half_size
        nx, ny = int(np.floor(2 * hx / cell)), int(np.floor(2 * hy / cell))
        x = (np.arange(nx) - 0.5 * (nx - 1)) * cell
        y = (np.arange(ny) - 0.5 * (ny - 1)) * cell
        xx, yy = np.meshgrid(x, y)
        initial = part.coating.layers(xx, yy)
        gx, gy = part.gradient(xx + part.center[0], yy + part.center[1])
        area = cell**2 * np.sqrt(1.0 + gx**2 + gy**2)
        return cls(part, x, y, initial, area, np.zeros((ny, nx)), LAYERS)

    @property
    def cell(self) -> float:
        """Cell size, m."""
        return float(self.x[1] - self.x[0])

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return self.removed.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of the map's outer edges, local, m (for ``imshow``)."""
        c = 0.5 * self.cell
        return (float(self.x[0] - c), float(self.x[-1] + c), float(self.y[0] - c), float(self.y[-1] + c))

    def depth_per_layer(self) -> Array:
        """Depth ground into every layer, then into the part, m, shape (ny, nx, L + 1)."""
        top = np.concatenate([np.zeros(self.shape + (1,)), np.cumsum(self.initial, axis=-1)], axis=-1)
        into = np.clip(self.removed[..., None] - top[..., :-1], 0.0, self.initial)
        below = np.maximum(self.removed - top[..., -1], 0.0)
        return np.concatenate([into, below[..., None]], axis=-1)

    def remaining(self) -> Array:
        """Thickness left of every layer, m, shape (ny, nx, L)."""
        return self.initial - self.depth_per_layer()[..., :-1]

    def removed_volume(self) -> float:
        """Volume ground off the map, m^3."""
        return float(np.sum(self.removed * self.area))


# ----------------------------------------------------------------------------------------------
# Grinding a time series into the map
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RemovalRun:
    """What one call of :func:`preston_removal` did.

    Attributes
    ----------
    samples : int
        Samples given.
    contact_time : float
        Time in contact (both ends of an interval at or above the threshold), s.
    impulse : float
        ``\\int F dt`` in contact, N s.
    volume : float
        Volume removed from the map, m^3 (``k_p v_rel`` times the impulse, less ``lost_volume``).
    lost_volume : float
        Volume the patch would have removed beyond the map's edge, m^3.
    gaps : int
        Intervals in contact longer than ``max_gap``, skipped.
    path : ndarray, shape (M, 2)
        Local (x, y) of the contact points of the stamps, m (for plots).
    """

    samples: int
    contact_time: float
    impulse: float
    volume: float
    lost_volume: float
    gaps: int
    path: Array


def tool_axes(orientation: ArrayLike, n: int, name: str = "orientation") -> Array:
    """Unit tool z axes, shape (n, 3), from tool z axes (n, 3) or quaternions wxyz (n, 4);
    ValueError (naming ``name``) on another shape, NaN or a zero axis."""
    o = np.asarray(orientation, float)
    if o.shape == (n, 4):
        z = quat.rotate(quat.as_quaternions(o, name, tol=1e-2), np.array([0.0, 0.0, 1.0]))
    elif o.shape == (n, 3):
        z = o
    else:
        raise ValueError(f"{name}: expected tool z axes (N, 3) or quaternions wxyz (N, 4) with N = {n}, got {o.shape}")
    norm = np.linalg.norm(z, axis=1, keepdims=True)
    if not np.all(np.isfinite(z)) or np.any(norm < 1e-9):
        raise ValueError(f"{name}: tool axes must be finite and non-zero")
    return z / norm


def preston_removal(hmap: HeightMap, footprint: ToolFootprint, t: ArrayLike, p: ArrayLike,
                    orientation: ArrayLike, fn: ArrayLike, kp: float = KP_DEFAULT,
                    contact_n: float = DEFAULT_CONTACT_N, max_gap: float = np.inf,
                    max_step: float | None = None) -> RemovalRun:
    """Grind a time series of tool samples into ``hmap`` (in place), by Preston's law.

    The samples are taken as piecewise linear in time; every interval between two samples that
    both press with at least ``contact_n`` adds, at its contact point, the patch's pressure
    times ``k_p v_rel dt`` (trapezoidal force). Intervals travelling more than ``max_step`` are
    split; consecutive pieces within ``max_step`` of travel are stamped as one (their impulse at
    its force-weighted mean point), so a 1 kHz stream costs no more than its path needs. The
    discrete pressure over the cells is normalised to integrate to the force, so the removed
    volume is exactly ``k_p v_rel \\int F dt`` (less what falls beyond the map's edge).

    Parameters
    ----------
    hmap : HeightMap
        Updated in place.
    footprint : ToolFootprint
    t : array_like, shape (N,)
        Time, s, non-decreasing.
    p : array_like, shape (N, 3)
        TCP position, world, m.
    orientation : array_like, shape (N, 3) or (N, 4)
        Tool z axis (into the part; normalised here) or tool orientation quaternions (wxyz).
    fn : array_like, shape (N,)
        Normal force the tool presses with, N.
    kp : float
        Preston coefficient, 1/Pa (m^2/N).
    contact_n : float
        Samples pressing with less than this are in the air, N.
    max_gap : float
        Intervals longer than this (s) are skipped (a hole in a recording, a re-anchored clock).
    max_step : float, optional
        Travel (m) within which samples are stamped together; default half a cell.

    Returns
    -------
    RemovalRun

    Raises
    ------
    ValueError
        On mismatched shapes, non-finite values, time going backwards, or a negative ``kp``.
    """
    t = np.asarray(t, float).reshape(-1)
    n = len(t)
    p = np.asarray(p, float)
    fn = np.asarray(fn, float).reshape(-1)
    if p.shape != (n, 3) or fn.shape != (n,):
        raise ValueError(f"expected t (N,), p (N, 3), fn (N,) with N = {n}, got p {p.shape}, fn {fn.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p)) and np.all(np.isfinite(fn))):
        raise ValueError("t, p and fn must be finite")
    if np.any(np.diff(t) < 0):
        raise ValueError("t must not go backwards")
    if not (np.isfinite(kp) and kp >= 0):
        raise ValueError(f"kp must be >= 0 1/Pa, got {kp}")
    if n < 2:
        return RemovalRun(n, 0.0, 0.0, 0.0, 0.0, 0, np.zeros((0, 2)))
    z = tool_axes(orientation, n)
    step = 0.5 * hmap.cell if max_step is None else float(max_step)
    if not step > 0:
        raise ValueError(f"max_step must be > 0 m, got {step}")
    part = hmap.part

    # Contact points: where the surface normal passes through the tip sphere's centre.
    nrm = part.normal(p[:, 0], p[:, 1])
    c = p - footprint.tip_radius * (z + nrm)

    dt = np.diff(t)
    pressing = (fn[:-1] >= contact_n) & (fn[1:] >= contact_n)
    gap = pressing & (dt > max_gap)
    idx = np.flatnonzero(pressing & ~gap & (dt > 0))
    if len(idx) == 0:
        return RemovalRun(n, 0.0, 0.0, 0.0, 0.0, int(gap.sum()), np.zeros((0, 2)))

    # Split long intervals into pieces of at most `step` travel (position, axis, force linear).
    chord = np.linalg.norm(c[idx + 1] - c[idx], axis=1)
    pieces = np.maximum(1, np.ceil(chord / step).astype(int))
    k = np.repeat(idx, pieces)
    frac = (np.arange(len(k)) - np.repeat(np.cumsum(pieces) - pieces, pieces) + 0.5) / np.repeat(pieces, pieces)
    w0, w1 = (1.0 - frac)[:, None], frac[:, None]
    cm = w0 * c[k] + w1 * c[k + 1]
    zm = w0 * z[k] + w1 * z[k + 1]
    fm = (1.0 - frac) * fn[k] + frac * fn[k + 1]
    dtm = dt[k] / np.repeat(pieces, pieces)

    # Stamp consecutive pieces within `step` of travel together.
    travel = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(cm, axis=0), axis=1))])
    group = np.floor(travel / step).astype(int)
    _, group = np.unique(group, return_inverse=True)
    ng = int(group.max()) + 1
    jm = fm * dtm
    impulse = np.bincount(group, jm, ng)
    duration = np.bincount(group, dtm, ng)
    centre = np.stack([np.bincount(group, jm * cm[:, j], ng) for j in range(3)], axis=1) / impulse[:, None]
    axis = np.stack([np.bincount(group, jm * zm[:, j], ng) for j in range(3)], axis=1)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    force = impulse / duration

    volume, lost = _stamp(hmap, footprint, centre, force, impulse, kp)
    local = centre[:, :2] - np.asarray(part.center[:2])
    return RemovalRun(n, float(dt[idx].sum()), float(impulse.sum()), volume, lost, int(gap.sum()), local)


def _stamp(hmap: HeightMap, footprint: ToolFootprint, centre: Array, force: Array, impulse: Array,
           kp: float) -> tuple[float, float]:
    """Add every stamp's depth (patch pressure x k_p v_rel dt) to the map; (volume on the map,
    volume beyond its edge), m^3."""
    part = hmap.part
    cell = hmap.cell
    ny, nx = hmap.shape
    x0, y0 = hmap.x[0], hmap.y[0]
    flat = hmap.removed.reshape(-1)
    rate = kp * footprint.speed
    on_map, beyond = 0.0, 0.0
    for s in range(0, len(centre), _CHUNK):
        cs, fs, js = centre[s:s + _CHUNK], force[s:s + _CHUNK], impulse[s:s + _CHUNK]
        a = footprint.radius(fs)
        half = int(np.ceil(a.max() / cell)) + 1
        off = np.arange(-half, half + 1)
        oi, oj = (v.reshape(-1) for v in np.meshgrid(off, off))  # column, row offsets
        lx, ly = cs[:, 0] - part.center[0], cs[:, 1] - part.center[1]
        ci = np.rint((lx - x0) / cell).astype(int)[:, None] + oi[None, :]
        cj = np.rint((ly - y0) / cell).astype(int)[:, None] + oj[None, :]
        # Cells' surface points and areas from the part itself, so a patch over the map's edge
        # is normalised over all of it and only the part beyond the edge is lost.
        wx, wy = x0 + ci * cell + part.center[0], y0 + cj * cell + part.center[1]
        surf = part.point(wx, wy)
        gx, gy = part.gradient(wx, wy)
        area = cell**2 * np.sqrt(1.0 + gx**2 + gy**2)
        n_c = part.normal(cs[:, 0], cs[:, 1])
        d = surf - cs[:, None, :]
        dn = np.einsum("gkj,gj->gk", d, n_c)
        r = np.sqrt(np.maximum(np.einsum("gkj,gkj->gk", d, d) - dn**2, 0.0))  # on the tangent plane
        w = footprint.shape(r / a[:, None])
        norm = np.sum(w * area, axis=1)
        # A patch smaller than a cell presses on the cell under its centre.
        tiny = norm <= 0
        if np.any(tiny):
            centre_k = np.argmin(np.abs(oi) + np.abs(oj))
            w[tiny, centre_k] = 1.0
            norm[tiny] = area[tiny, centre_k]
        depth = rate * js[:, None] * w / norm[:, None]
        inside = (ci >= 0) & (ci < nx) & (cj >= 0) & (cj < ny)
        flat += np.bincount((cj * nx + ci)[inside], depth[inside], flat.size)
        on_map += float(np.sum((depth * area)[inside]))
        beyond += float(np.sum((depth * area)[~inside]))
    return on_map, beyond


__all__ = [
    "CRAFTSMAN_FEED", "CRAFTSMAN_FORCE", "CRAFTSMAN_PAINT", "CRAFTSMAN_PASSES", "DEFAULT_CELL", "DEFAULT_CONTACT_N",
    "DISC", "DISTRIBUTIONS", "FOOTPRINTS", "GONE_TOL", "HeightMap", "KP_DEFAULT", "PEN", "RemovalRun",
    "ToolFootprint", "calibrate_kp", "get_footprint", "preston_removal",
]
