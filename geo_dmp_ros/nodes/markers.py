"""visualization_msgs views of a grind, for RViz and Foxglove's 3D panel (and the bags).

- :func:`surface_marker`: the encoded surface as a TRIANGLE_LIST coloured by the force field
  (viridis over the mesh's min..max force), from a :class:`~geo_dmp_ros.core.surface_mesh.SurfaceMesh`.
- :class:`ToolMarkers`: the mounted tool (a CYLINDER from the F/T sensor to the TCP, along the
  tool axis) and the measured contact force (an ARROW from the TCP, :data:`FORCE_ARROW_SCALE`
  m per newton; below :data:`FORCE_ARROW_MIN` the arrow is deleted, ``action`` DELETE, since a
  zero-length arrow is invalid), updated in place so a control loop builds no new messages.

All in one frame (``world``); lifetime 0 (until replaced).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from numpy.typing import ArrayLike
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..core import quaternion as quat
from .conversions import stamp_from_ns

if TYPE_CHECKING:  # (a hint only: the controller, which draws the tool, need not import scipy)
    from ..core.surface_mesh import SurfaceMesh

#: Force arrow length per newton, m/N (20 N: a 10 cm arrow).
FORCE_ARROW_SCALE = 0.005
#: Below this measured force (N) the force arrow is deleted instead of drawn.
FORCE_ARROW_MIN = 0.5
#: Tool body diameters drawn, m (the disc's grinding disc, the pen's body).
TOOL_DIAMETER = {"disc": 0.08, "pen": 0.032}

#: viridis, 17 evenly spaced samples (matplotlib's table), RGB.
_VIRIDIS = np.array([
    (0.267, 0.005, 0.329), (0.282, 0.095, 0.417), (0.279, 0.175, 0.483), (0.259, 0.252, 0.525),
    (0.230, 0.322, 0.546), (0.199, 0.388, 0.555), (0.173, 0.449, 0.558), (0.149, 0.508, 0.557),
    (0.128, 0.567, 0.551), (0.121, 0.626, 0.533), (0.158, 0.684, 0.502), (0.246, 0.739, 0.452),
    (0.369, 0.789, 0.383), (0.516, 0.831, 0.294), (0.678, 0.864, 0.190), (0.846, 0.887, 0.100),
    (0.993, 0.906, 0.144)])


def viridis(values: ArrayLike, lo: float, hi: float) -> np.ndarray:
    """RGBA colours (K, 4), alpha 1, of ``values`` (K,) on viridis over [lo, hi] (clipped; the
    middle colour for all when hi <= lo)."""
    v = np.asarray(values, float).reshape(-1)
    t = np.clip((v - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.full(len(v), 0.5)
    x = t * (len(_VIRIDIS) - 1)
    rgb = np.column_stack([np.interp(x, np.arange(len(_VIRIDIS)), _VIRIDIS[:, k]) for k in range(3)])
    return np.column_stack([rgb, np.ones(len(v))])


def surface_marker(mesh: SurfaceMesh, frame_id: str, stamp: Time, ns: str = "surface", marker_id: int = 0) -> Marker:
    """The mesh as a TRIANGLE_LIST Marker: three points per triangle, one colour per point
    (viridis over the mesh's force range, alpha 1); ``text`` names the range."""
    lo, hi = mesh.force_range
    order = mesh.triangles.reshape(-1)
    pts = mesh.vertices[order].tolist()
    cols = viridis(mesh.force, lo, hi)[order].tolist()
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    m.ns, m.id = ns, marker_id
    m.type, m.action = Marker.TRIANGLE_LIST, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 1.0
    m.color.r = m.color.g = m.color.b = m.color.a = 1.0
    m.points = [Point(x=x, y=y, z=z) for x, y, z in pts]
    m.colors = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in cols]
    m.text = f"force {lo:.1f}..{hi:.1f} N (viridis)"
    return m


class ToolMarkers:
    """The tool and the measured force as one MarkerArray, updated in place.

    Parameters
    ----------
    frame_id : str
        Frame of the poses given to :meth:`update` (``world``).
    tool_length : float
        Sensor-to-TCP distance, m: the cylinder ends at the TCP, along -z_tool.
    tool_diameter : float
        m.
    """

    def __init__(self, frame_id: str, tool_length: float, tool_diameter: float,
                 force_scale: float = FORCE_ARROW_SCALE, min_force: float = FORCE_ARROW_MIN) -> None:
        if not (tool_length > 0 and tool_diameter > 0 and force_scale > 0 and min_force > 0):
            raise ValueError("ToolMarkers: tool length, diameter, force scale and minimum force must be positive")
        self.length, self.scale, self.min_force = float(tool_length), float(force_scale), float(min_force)
        tool = Marker(ns="tool", id=0, type=Marker.CYLINDER, action=Marker.ADD)
        tool.scale.x = tool.scale.y = float(tool_diameter)
        tool.scale.z = self.length
        tool.color.r, tool.color.g, tool.color.b, tool.color.a = 0.6, 0.6, 0.65, 0.8
        arrow = Marker(ns="force", id=0, type=Marker.ARROW, action=Marker.ADD)
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.004, 0.008, 0.01  # shaft, head diameter, head length
        arrow.color.r, arrow.color.g, arrow.color.b, arrow.color.a = 0.9, 0.1, 0.1, 1.0
        self._ends = [Point(), Point()]
        for m in (tool, arrow):
            m.header.frame_id = frame_id
        self.tool, self.arrow = tool, arrow
        self.msg = MarkerArray(markers=[tool, arrow])

    def update(self, stamp_ns: int, p_tcp: ArrayLike, r_tcp: ArrayLike, force_world: ArrayLike | None) -> MarkerArray:
        """The markers for TCP position (3,) m, rotation (3, 3) and measured force (3,) N in the
        same frame (None: unknown, the arrow is deleted). Returns the updated message."""
        p = np.asarray(p_tcp, float)
        r = np.asarray(r_tcp, float)
        stamp_from_ns(stamp_ns, self.tool.header.stamp)
        stamp_from_ns(stamp_ns, self.arrow.header.stamp)
        c = p - 0.5 * self.length * r[:, 2]
        pose = self.tool.pose
        pose.position.x, pose.position.y, pose.position.z = float(c[0]), float(c[1]), float(c[2])
        w, x, y, z = quat.from_matrix(r)
        pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z = float(w), float(x), float(y), float(z)
        f = None if force_world is None else np.asarray(force_world, float)
        n = float(np.linalg.norm(f)) if f is not None else 0.0
        if not np.isfinite(n) or n < self.min_force:
            self.arrow.action = Marker.DELETE
            self.arrow.points = []
            return self.msg
        tip = p + self.scale * f
        a, b = self._ends
        a.x, a.y, a.z = float(p[0]), float(p[1]), float(p[2])
        b.x, b.y, b.z = float(tip[0]), float(tip[1]), float(tip[2])
        self.arrow.action = Marker.ADD
        self.arrow.points = self._ends
        self.arrow.scale.z = min(0.01, 0.3 * self.scale * n)  # the head at most 30 % of the arrow
        return self.msg


__all__ = ["FORCE_ARROW_MIN", "FORCE_ARROW_SCALE", "TOOL_DIAMETER", "ToolMarkers", "surface_marker", "viridis"]
