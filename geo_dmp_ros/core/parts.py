"""Analytic design models of the workpieces: free-form surfaces and the C-shaped chamfer part.

One module owns the geometry so that the surface experiment (ground truth), the MuJoCo scene
(hfields, meshes) and the simulated craftsman all see the same part.

Frames and units: world frame (robot base at the origin, z up), metres, newtons. The tool frame
has its z axis along the tool, pointing *into* the part (the pressing direction), so the design
tool orientation on a surface with outward normal n has z_tool = -n. The normal force fn is the
force the tool presses along +z_tool, positive in contact.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quaternion as quat
from .coating import Coating

Array = NDArray[np.float64]

HeightFn = Callable[[Array, Array], Array]


@dataclass(frozen=True)
class FreeFormPart:
    """A free-form surface z = z0 + h(x - xc, y - yc) over a rectangle, with a force map.

    Attributes
    ----------
    name : str
    center : tuple of float
        (xc, yc, z0), metres, world frame: the centre of the part and its base height.
    half_size : tuple of float
        Half extents (hx, hy) of the demonstrable region in x and y, metres.
    h : callable
        Height above z0 in metres, of local (x, y) arrays (broadcast).
    f : callable
        Design normal force in newtons, of local (x, y) arrays: the craftsman presses harder
        where the coating is thicker.
    description : str
    coating : Coating, optional
        Paint over putty (:mod:`~geo_dmp_ros.core.coating`); ``h`` is then the top of the paint.
    """

    name: str
    center: tuple[float, float, float]
    half_size: tuple[float, float]
    h: HeightFn
    f: HeightFn
    description: str
    coating: Coating | None = None

    def _local(self, x: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
        return np.asarray(x, float) - self.center[0], np.asarray(y, float) - self.center[1]

    def height(self, x: ArrayLike, y: ArrayLike) -> Array:
        """World z of the surface at world (x, y), metres."""
        lx, ly = self._local(x, y)
        return self.center[2] + self.h(lx, ly)

    def gradient(self, x: ArrayLike, y: ArrayLike, eps: float = 1e-6) -> tuple[Array, Array]:
        """(dz/dx, dz/dy) by central differences of the analytic height (exact to ~1e-9)."""
        lx, ly = self._local(x, y)
        gx = (self.h(lx + eps, ly) - self.h(lx - eps, ly)) / (2 * eps)
        gy = (self.h(lx, ly + eps) - self.h(lx, ly - eps)) / (2 * eps)
        return gx, gy

    def point(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Surface points, shape (..., 3)."""
        xx, yy = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        return np.stack([xx, yy, self.height(xx, yy)], axis=-1)

    def normal(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Outward (upward) unit normals, shape (..., 3)."""
        gx, gy = self.gradient(x, y)
        n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def force(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Design normal force at world (x, y), newtons."""
        lx, ly = self._local(x, y)
        return np.broadcast_to(np.asarray(self.f(lx, ly), float), np.broadcast(lx, ly).shape).copy()

    def design_orientation(self, x: ArrayLike, y: ArrayLike, feed_dir: ArrayLike = (1.0, 0.0, 0.0)) -> Array:
        """Design tool orientation (wxyz): z_tool = -normal, x_tool along the feed direction
        projected on the tangent plane. Shape (..., 4)."""
        n = self.normal(x, y)
        hint = np.broadcast_to(np.asarray(feed_dir, float), n.shape)
        return quat.frame_from_z_and_x(-n, hint)

    def top_z(self, samples: int = 61) -> float:
        """World z of the surface's highest point over its rectangle, m (the maximum over a
        ``samples`` x ``samples`` grid of the rectangle, corners included)."""
        gx = np.linspace(self.center[0] - self.half_size[0], self.center[0] + self.half_size[0], samples)
        gy = np.linspace(self.center[1] - self.half_size[1], self.center[1] + self.half_size[1], samples)
        return float(np.max(self.height(*np.meshgrid(gx, gy))))

    def contains(self, x: ArrayLike, y: ArrayLike, margin: float = 0.0) -> Array:
        """Whether world (x, y) lies inside the demonstrable rectangle shrunk by ``margin``."""
        lx, ly = self._local(x, y)
        return (np.abs(lx) <= self.half_size[0] - margin) & (np.abs(ly) <= self.half_size[1] - margin)


def _sigmoid(x: Array) -> Array:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _gentle_h(x: Array, y: Array) -> Array:
    # A gentle wave: 15 mm amplitude over the 0.3 m part, slopes below 10 degrees.
    return 0.015 * np.cos(np.pi * x / 0.3) * np.cos(np.pi * y / 0.4) + 0.006 * np.sin(2 * np.pi * y / 0.3)


def _gentle_f(x: Array, y: Array) -> Array:
    # Thicker coating on the left half (x < 0): 20 N there, 12 N on the right, 15 mm transition.
    return 12.0 + 8.0 * _sigmoid(-x / 0.0075)


def _curved_h(x: Array, y: Array) -> Array:
    # A strongly curved dome (radius of curvature about 0.1 m at its top, slopes up to 30 deg).
    return 0.045 * np.exp(-(x**2 + (0.8 * y) ** 2) / (2 * 0.065**2))


def _curved_f(x: Array, y: Array) -> Array:
    # Coating thickest on the dome: 25 N on top, 12 N at the rim.
    return 12.0 + 13.0 * np.exp(-(x**2 + y**2) / (2 * 0.06**2))


def _ridge_h(x: Array, y: Array) -> Array:
    # A roof with a crease along y (fillet radius about 25 mm) on a slow swell: a sharp feature.
    e = 0.005
    return 0.03 - 0.2 * (np.sqrt(x**2 + e**2) - e) + 0.01 * np.sin(np.pi * y / 0.3)


def _ridge_f(x: Array, y: Array) -> Array:
    # Harder along the crease (paint gathers there), stepping down on the +y half.
    return 14.0 + 8.0 * np.exp(-(x**2) / (2 * 0.02**2)) - 4.0 * _sigmoid(y / 0.0075)


def coated_part(base: FreeFormPart, coating: Coating, name: str = "coated") -> FreeFormPart:
    """``base``'s shape under ``coating``, with the craftsman's force following the paint."""
    return FreeFormPart(
        name, base.center, base.half_size, base.h, coating.craftsman_force,
        f"{base.name} shape, {coating.putty * 1000:.1f} mm putty, paint {coating.spec}; force follows the paint",
        coating,
    )


FREEFORM_PARTS: dict[str, FreeFormPart] = {
    "gentle": FreeFormPart(
        "gentle", (0.6, 0.0, 0.20), (0.15, 0.15), _gentle_h, _gentle_f,
        "gentle wave, 15 mm amplitude; force steps from 20 N (left) to 12 N (right)",
    ),
    "curved": FreeFormPart(
        "curved", (0.6, 0.0, 0.20), (0.15, 0.15), _curved_h, _curved_f,
        "dome 45 mm high, curvature radius ~0.1 m; force 25 N on top to 12 N at the rim",
    ),
    "ridge": FreeFormPart(
        "ridge", (0.6, 0.0, 0.20), (0.15, 0.15), _ridge_h, _ridge_f,
        "roof crease along y with a 25 mm fillet, 11 deg flanks; force peaks on the crease",
    ),
}
#: The paper's coated free-form part (Figs. 14, 17): the dome under 2.5 mm putty and paint 2 mm
#: (left) / 1 mm (right); the craftsman presses 20 N over the thick half, 12 N over the thin one.
FREEFORM_PARTS["coated"] = coated_part(FREEFORM_PARTS["curved"], Coating.from_spec())

#: The parts of the offline surface experiment (the coated one has its own: removal).
SURFACE_EXPERIMENT_PARTS = ("gentle", "curved", "ridge")


def get_freeform_part(name: str) -> FreeFormPart:
    """The built-in free-form part called ``name`` (one of FREEFORM_PARTS)."""
    try:
        return FREEFORM_PARTS[name]
    except KeyError:
        raise ValueError(f"unknown part {name!r}; built-in parts: {', '.join(FREEFORM_PARTS)}") from None


#: How far the craftsman (and a grind that follows him) leans the pen about the feed from the
#: chamfer's normal, degrees (for the arm's reach on the C-shaped part).
CHAMFER_TILT_DEG = -30.0


@dataclass(frozen=True)
class ChamferPart:
    """A C-shaped plate whose outer top edge carries a 45-degree chamfer.

    The chamfer centre line is a circle of radius ``radius`` at height ``z_edge`` about
    ``center``; the C spans the angles [phi_start, phi_start + sweep] (counter-clockwise).
    The tool presses along the chamfer's inward normal, so across the pass the tool turns
    by ``sweep`` about the vertical while its net rotation is only 360 - sweep degrees.

    Attributes
    ----------
    center : tuple of float
        (xc, yc) of the circle, metres.
    z_edge : float
        Height of the chamfer centre line, metres.
    radius : float
        Radius of the chamfer centre line, metres.
    phi_start, sweep : float
        Start angle and angular extent of the C, radians.
    thickness : float
        Plate thickness, metres (top face at z_edge + chamfer/2).
    chamfer : float
        Chamfer leg length, metres.
    inner_radius : float
        Inner radius of the C, metres.
    """

    center: tuple[float, float] = (0.6, 0.0)
    z_edge: float = 0.20
    radius: float = 0.08
    phi_start: float = np.deg2rad(135.0)
    sweep: float = np.deg2rad(270.0)
    thickness: float = 0.012
    chamfer: float = 0.004
    inner_radius: float = 0.045

    @property
    def top_z(self) -> float:
        """World z of the plate's top face, m (the chamfer centre line is mid-face)."""
        return self.z_edge + self.chamfer / 2.0

    def cross_section(self) -> Array:
        """The plate's cross-section, shape (5, 2): (r, z) m of inner bottom, inner top, chamfer
        top, chamfer bottom, outer bottom.

        Raises
        ------
        ValueError
            If the inner radius does not leave a plate inside the chamfer.
        """
        outer = self.radius + self.chamfer / 2.0  # the chamfer centre line is mid-face
        if not 0.0 < self.inner_radius < outer - self.chamfer:
            raise ValueError(f"ChamferPart: inner radius {self.inner_radius} must lie in (0, {outer - self.chamfer})")
        top = self.top_z
        bottom = top - self.thickness
        return np.array([
            [self.inner_radius, bottom], [self.inner_radius, top], [outer - self.chamfer, top],
            [outer, top - self.chamfer], [outer, bottom],
        ])

    def edge_point(self, phi: ArrayLike) -> Array:
        """Points on the chamfer centre line at angles phi (rad), shape (..., 3)."""
        p = np.asarray(phi, float)
        return np.stack(
            [self.center[0] + self.radius * np.cos(p), self.center[1] + self.radius * np.sin(p),
             np.full_like(p, self.z_edge)],
            axis=-1,
        )

    def chamfer_normal(self, phi: ArrayLike) -> Array:
        """Outward unit normal of the 45-degree chamfer face at angle phi, shape (..., 3)."""
        p = np.asarray(phi, float)
        return np.stack([np.cos(p), np.sin(p), np.ones_like(p)], axis=-1) / np.sqrt(2.0)

    def tangent(self, phi: ArrayLike) -> Array:
        """Unit tangent of the edge in the direction of increasing phi, shape (..., 3)."""
        p = np.asarray(phi, float)
        return np.stack([-np.sin(p), np.cos(p), np.zeros_like(p)], axis=-1)

    def design_orientation(self, phi: ArrayLike, tilt_deg: float = 0.0) -> Array:
        """Tool orientation (wxyz) pressing into the chamfer (z_tool = -normal), x_tool along the
        feed; ``tilt_deg`` leans the tool further about the feed direction. Shape (..., 4)."""
        n = self.chamfer_normal(phi)
        t = self.tangent(phi)
        q = quat.frame_from_z_and_x(-n, t)
        if tilt_deg:
            q = quat.multiply(q, quat.from_axis_angle([1.0, 0.0, 0.0], np.deg2rad(tilt_deg)))
        return q

    def phi_end(self) -> float:
        return self.phi_start + self.sweep


CHAMFER_PART = ChamferPart()

#: Every built-in part by name: the free-form surfaces and the chamfer plate.
PART_NAMES: tuple[str, ...] = tuple(FREEFORM_PARTS) + ("chamfer",)


def get_part(name: str) -> FreeFormPart | ChamferPart:
    """The built-in part called ``name`` (one of :data:`PART_NAMES`): a free-form surface or the
    chamfer plate."""
    if name == "chamfer":
        return CHAMFER_PART
    if name in FREEFORM_PARTS:
        return FREEFORM_PARTS[name]
    raise ValueError(f"unknown part {name!r}; parts: {', '.join(PART_NAMES)}")
