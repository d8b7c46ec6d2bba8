"""A video of an executed grind, rendered from its bag's ground truth with MuJoCo offscreen.

The cell's MuJoCo model is built as the simulation builds it (:func:`geo_dmp_ros.sim.scene.build_model`
with the bag's part and tool); every frame puts the arm at the recorded ``joint_states``
(matched by joint name, linearly interpolated), runs ``mj_forward`` and renders one of the
scene's cameras ('cell': the whole arm, 'closeup': tool and part). Into each frame's scene go
extra decorative geoms:

- the measured normal force (``ft_sensor/wrench``, the environment on the tool: ``fn =
  -force.z``, smoothed by a centred :data:`FORCE_WINDOW_S` moving average) as an arrow of
  :data:`ARROW_MM_PER_N` mm/N, standing on the part beside the tool on the camera's side (the
  tool would hide it at the contact point itself) and pointing the way the part pushes the tool
  (out of the part, along ``-z_tool``);
- the executed path so far (``sim/tool_pose``, where the tool ground: pressing with at least
  ``contact_n`` and, when the bag has set-points, a force commanded) as a line of capsules;
- faintly, the set-points' path (``grind/desired_pose`` where a force is commanded), when the
  bag has it;
- on a coated part, the coating as it is ground away: Preston's law (:mod:`geo_dmp_ros.core.removal`)
  run on the ground truth up to each frame's time, the part's coating texture redrawn from the
  paint left and uploaded to the GL context (:func:`mujoco.mjr_uploadTexture`).

Rendering costs about 40-60 ms a frame at 480x360 on Mesa's software GL (llvmpipe) with the
default ``quality="fast"`` (no shadows, no multisampling; 'high' is the model's own look and
five to eight times slower there); see ``geo-dmp video``'s output for the figures of a run.

Frame ``k`` shows the bag at ``start + k * speed / fps`` (s from the first ground-truth message);
times are the messages' header stamps when every stamp of the three ground-truth topics is set
and none goes backwards (the simulator stamps them with its own time), else the receive times,
as :func:`geo_dmp_ros.experiments.removal.read_ground_truth` reads them. The MP4 (H.264,
yuv420p) is encoded by the ffmpeg binary that ``imageio-ffmpeg`` carries. ROS-free.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
from numpy.typing import NDArray

from ..core import quaternion as quat
from ..core.demonstration import stamps_usable
from ..core.removal import DEFAULT_CELL, DEFAULT_CONTACT_N, KP_DEFAULT, HeightMap, get_footprint, preston_removal
from ..core.resample import interp_rows
from ..io.bag_reader import BagInfo, header_stamp_ns, open_bag, read_topics
from ..robot import model as desc
from .cell_report import moving_average

Array = NDArray[np.float64]

#: The simulator's ground truth a video is made of.
GROUND_TRUTH_TOPICS = ("joint_states", "sim/tool_pose", "ft_sensor/wrench")
#: The set-points, drawn when the bag has them.
SETPOINT_TOPICS = ("grind/desired_pose", "grind/desired_wrench")
#: Their message types.
TOPIC_TYPES = {"joint_states": "sensor_msgs/msg/JointState", "sim/tool_pose": "geometry_msgs/msg/PoseStamped",
               "ft_sensor/wrench": "geometry_msgs/msg/WrenchStamped",
               "grind/desired_pose": "geometry_msgs/msg/PoseStamped",
               "grind/desired_wrench": "geometry_msgs/msg/WrenchStamped"}
CAMERAS = ("cell", "closeup")
QUALITIES = ("fast", "high")
#: Length of the force arrow, mm per N.
ARROW_MM_PER_N = 5.0
#: The force shown is a centred moving average over this long, s (the 1 kHz stream is noisy).
FORCE_WINDOW_S = 0.025
#: No arrow below this force, N.
ARROW_MIN_N = 0.5
#: Colours (rgba) of the overlays, drawn emissive so that light and shadow do not change them:
#: the force arrow magenta (nothing else in the cell is), the executed path amber, the
#: set-points light blue and translucent.
FORCE_RGBA = (1.0, 0.0, 1.0, 1.0)
TRACE_RGBA = (1.0, 0.7, 0.0, 1.0)
SETPOINT_RGBA = (0.3, 0.7, 1.0, 0.45)
#: Overlay sizes per camera, m: (arrow shaft radius, executed path radius, set-point path radius).
OVERLAY_SIZES = {"closeup": (0.004, 0.0015, 0.0008), "cell": (0.008, 0.003, 0.0016)}
#: Path overlays: one capsule per this much travel, m; a longer step between two samples
#: breaks the line (the tool lifted and touched down elsewhere).
TRACE_STEP = 0.002
TRACE_BREAK = 0.01
#: How far beside the tool's axis the force arrow stands, m: the tool's radius and a margin.
ARROW_OFFSET = {"disc": 0.05, "pen": 0.025}
#: Geoms kept free in the scene for the arrow and the partial last path segment.
_RESERVE_GEOMS = 8


@dataclass(frozen=True)
class GroundTruth:
    """The simulator's ground truth (and the set-points) of one execution bag.

    Attributes
    ----------
    name : str
        The bag.
    t_joints : ndarray, shape (N,)
        Times of the joint states, s from the first ground-truth message.
    q : ndarray, shape (N, 7)
        Joint positions, rad, in :data:`geo_dmp_ros.robot.model.JOINT_NAMES` order.
    t_pose : ndarray, shape (M,)
        Times of the tool poses, s.
    p : ndarray, shape (M, 3)
        TCP position, world, m.
    axis : ndarray, shape (M, 3)
        Tool z axis (into the part), world, unit.
    t_wrench : ndarray, shape (K,)
        Times of the F/T samples, s.
    fn : ndarray, shape (K,)
        Measured normal force (the tool pressing along +z_tool), N.
    p_des : ndarray, shape (D, 3)
        Set-point positions that command a force (> 1 N), in receive order, m; empty without
        set-points.
    t_cmd, fn_cmd : ndarray, shape (C,)
        Times (s) and commanded normal force (N) of ``grind/desired_wrench``; empty without
        set-points.
    clock : str
        ``"header stamps"`` or ``"receive times"``: what the times are.
    """

    name: str
    t_joints: Array
    q: Array
    t_pose: Array
    p: Array
    axis: Array
    t_wrench: Array
    fn: Array
    p_des: Array = field(default_factory=lambda: np.zeros((0, 3)))
    t_cmd: Array = field(default_factory=lambda: np.zeros(0))
    fn_cmd: Array = field(default_factory=lambda: np.zeros(0))
    clock: str = "header stamps"

    def grinding(self, t: Array, fn: Array, contact_n: float) -> NDArray[np.bool_]:
        """Where the tool grinds at times ``t`` given the force ``fn`` there: pressing with
        ``contact_n`` or more and, when the bag has set-points, a force commanded (> 1 N; as
        :func:`geo_dmp_ros.experiments.cell_report.grinding_mask`: a jolt of the moving arm in
        the air is not a contact)."""
        mask = np.asarray(fn) >= contact_n
        if len(self.t_cmd):
            mask &= np.interp(t, self.t_cmd, self.fn_cmd, left=0.0, right=0.0) > 1.0
        return mask

    @property
    def span(self) -> tuple[float, float]:
        """First and last joint-state time, s: what can be shown."""
        return float(self.t_joints[0]), float(self.t_joints[-1])



def _joint_rows(info: BagInfo, msgs: list[tuple[Any, Any]]) -> Array:
    """Joint positions (N, 7) in the chain order, matched by name (a message without names
    must hold the 7 joints in that order)."""
    rows = np.empty((len(msgs), 7))
    cache: dict[tuple[str, ...], NDArray[np.intp]] = {}
    for i, (raw, m) in enumerate(msgs):
        names = tuple(m.name)
        pos = np.asarray(m.position, float)
        idx = cache.get(names)
        if idx is None:
            if not names and len(pos) == 7:
                idx = np.arange(7)
            else:
                missing = [n for n in desc.JOINT_NAMES if n not in names]
                if missing:
                    raise ValueError(f"{info.path}: /joint_states at {raw.log_time_ns} ns lacks the arm's joints "
                                     f"{', '.join(missing)} (has: {', '.join(names) or 'no names'})")
                idx = np.array([names.index(n) for n in desc.JOINT_NAMES])
            cache[names] = idx
        if len(pos) <= int(idx.max()):
            raise ValueError(f"{info.path}: /joint_states at {raw.log_time_ns} ns has {len(pos)} positions for "
                             f"{len(names)} names")
        rows[i] = pos[idx]
    return rows


def read_ground_truth(bag: str | os.PathLike[str]) -> GroundTruth:
    """Read an execution bag's ground truth (:data:`GROUND_TRUTH_TOPICS`) and, when present, its
    set-points' path.

    Raises
    ------
    ValueError
        If a ground-truth topic is missing or empty (naming every one that is), has another
        type, or the joint states lack the arm's joints; bag errors (incomplete, corrupt,
        missing) as ValueError or FileNotFoundError, naming the bag.
    """
    info = open_bag(bag)
    have = set(info.topics)
    missing = [n for n in GROUND_TRUTH_TOPICS if f"/{n}" not in have]
    empty = [n for n in GROUND_TRUTH_TOPICS if f"/{n}" in have and info.topics[f"/{n}"].count == 0]
    if missing or empty:
        why = []
        if missing:
            why.append(f"{' and '.join('/' + n for n in missing)} not in the bag")
        if empty:
            why.append(f"{' and '.join('/' + n for n in empty)} empty")
        raise ValueError(f"{info.path}: no ground truth to render (the simulator's joint states, tool pose and "
                         f"force): {'; '.join(why)} (topics: {', '.join(sorted(have)) or 'none'})")
    setpoints = all(f"/{n}" in have and info.topics[f"/{n}"].count > 0 for n in SETPOINT_TOPICS)
    wanted = list(GROUND_TRUTH_TOPICS) + (list(SETPOINT_TOPICS) if setpoints else [])
    for n in wanted:
        if info.topics[f"/{n}"].msgtype != TOPIC_TYPES[n]:
            raise ValueError(f"{info.path}: /{n} is {info.topics[f'/{n}'].msgtype}, expected {TOPIC_TYPES[n]}")
    data = read_topics(info, wanted)
    js, poses, wrenches = (data[n] for n in GROUND_TRUTH_TOPICS)
    stamps = [np.array([header_stamp_ns(m) for _, m in data[n]], dtype=np.int64) for n in GROUND_TRUTH_TOPICS]
    if all(stamps_usable(st) for st in stamps):
        times, clock = stamps, "header stamps"
    else:  # no usable stamps: when the recorder got the messages
        times = [np.array([r.log_time_ns for r, _ in data[n]], dtype=np.int64) for n in GROUND_TRUTH_TOPICS]
        clock = "receive times"
    t0 = min(int(t.min()) for t in times)
    tj, tp, tw = ((t - t0) * 1e-9 for t in times)
    q = _joint_rows(info, js)
    p = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in poses], float)
    qwxyz = np.array([[m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z]
                      for _, m in poses], float)
    fn = -np.array([m.wrench.force.z for _, m in wrenches], float)  # environment on tool: fn = -force.z
    oj, op, ow = (np.argsort(t, kind="stable") for t in (tj, tp, tw))
    axis = quat.rotate(qwxyz[op], np.array([0.0, 0.0, 1.0])).reshape(-1, 3)
    p_des, t_cmd, fn_cmd = np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    if setpoints:
        dp, dw = data["grind/desired_pose"], data["grind/desired_wrench"]
        st_dp = np.array([header_stamp_ns(m) for _, m in dp], dtype=np.int64)
        st_dw = np.array([header_stamp_ns(m) for _, m in dw], dtype=np.int64)
        if not (clock == "header stamps" and stamps_usable(st_dp) and stamps_usable(st_dw)):
            st_dp = np.array([r.log_time_ns for r, _ in dp], dtype=np.int64)
            st_dw = np.array([r.log_time_ns for r, _ in dw], dtype=np.int64)
        od = np.argsort(st_dw, kind="stable")
        t_cmd = (st_dw[od] - t0) * 1e-9
        fn_cmd = np.array([m.wrench.force.z for _, m in dw], float)[od]
        cmd = np.interp((st_dp - t0) * 1e-9, t_cmd, fn_cmd, left=0.0, right=0.0)
        p_des = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in dp], float)[cmd > 1.0]
    return GroundTruth(str(bag), tj[oj], q[oj], tp[op], p[op], axis, tw[ow], fn[ow], p_des, t_cmd, fn_cmd, clock)


# ----------------------------------------------------------------------------------------------
# Options and frame times
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VideoOptions:
    """How to render a grind.

    Attributes
    ----------
    part : str
        Scene part (gentle, curved, ridge, coated, chamfer).
    tool : str
        'disc' or 'pen'.
    fps : float
        Frames per second of the video.
    width, height : int
        Frame size, pixels (even: H.264 4:2:0).
    camera : str
        'closeup' or 'cell'.
    speed : float
        Playback speed: bag seconds per video second.
    start, end : float, optional
        Bag times to show, s from the first ground-truth message (default: all of it).
    coating : bool
        On a coated part, grind the coating away as the video goes.
    quality : str
        'fast': no shadows, no multisampling; 'high': the model's own look (4096 px shadow map,
        4x multisampling), five to eight times slower on a software GL such as Mesa's llvmpipe.
    setpoints : bool
        Draw the set-points' path.
    mm_per_n : float
        Force arrow length, mm/N.
    contact_n : float
        The executed path is drawn, and the coating ground, where the tool presses with this
        much or more, N.
    kp : float
        Preston coefficient for the coating, 1/Pa.
    cell : float
        Removal map cell size, m.
    """

    part: str
    tool: str = "disc"
    fps: float = 15.0
    width: int = 480
    height: int = 360
    camera: str = "closeup"
    speed: float = 1.0
    start: float | None = None
    end: float | None = None
    coating: bool = True
    quality: str = "fast"
    setpoints: bool = True
    mm_per_n: float = ARROW_MM_PER_N
    contact_n: float = DEFAULT_CONTACT_N
    kp: float = KP_DEFAULT
    cell: float = DEFAULT_CELL

    def check(self) -> None:
        """Raise ValueError naming the first option out of range."""
        from ..core.parts import PART_NAMES

        if self.part not in PART_NAMES:
            raise ValueError(f"unknown part {self.part!r}; parts: {', '.join(PART_NAMES)}")
        if self.tool not in desc.TOOLS:
            raise ValueError(f"unknown tool {self.tool!r}; tools: {', '.join(desc.TOOLS)}")
        if self.quality not in QUALITIES:
            raise ValueError(f"unknown quality {self.quality!r}; qualities: {', '.join(QUALITIES)}")
        if self.camera not in CAMERAS:
            raise ValueError(f"unknown camera {self.camera!r}; cameras: {', '.join(CAMERAS)}")
        if not (np.isfinite(self.fps) and 0 < self.fps <= 120):
            raise ValueError(f"fps must be in (0, 120], got {self.fps}")
        if not (np.isfinite(self.speed) and 0 < self.speed <= 100):
            raise ValueError(f"speed must be in (0, 100], got {self.speed}")
        if not (16 <= self.width <= 1280 and 16 <= self.height <= 960):
            raise ValueError(f"frame size {self.width}x{self.height} outside 16x16 .. 1280x960")
        if self.width % 2 or self.height % 2:
            raise ValueError(f"frame size {self.width}x{self.height}: width and height must be even (H.264 4:2:0)")
        if not (np.isfinite(self.mm_per_n) and self.mm_per_n > 0):
            raise ValueError(f"arrow scale must be > 0 mm/N, got {self.mm_per_n}")
        if not (np.isfinite(self.contact_n) and self.contact_n > 0):
            raise ValueError(f"contact threshold must be > 0 N, got {self.contact_n}")
        for name in ("start", "end"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0 s, got {v}")
        if self.start is not None and self.end is not None and self.end <= self.start:
            raise ValueError(f"end ({self.end:g} s) must be after start ({self.start:g} s)")


def default_tool(part: str) -> str:
    """The tool the cell mounts for ``part`` (as scripts/cell_up.sh): the pen on the chamfer,
    the disc otherwise."""
    return "pen" if part == "chamfer" else "disc"


def frame_times(span: tuple[float, float], fps: float, speed: float, start: float | None = None,
                end: float | None = None) -> Array:
    """Bag times (s) of the video's frames: from ``start`` to ``end`` (within ``span``, the
    joint states' first and last time) every ``speed / fps`` seconds; shape
    (floor((end - start) fps / speed) + 1,).

    Raises
    ------
    ValueError
        If the window holds no time of the bag.
    """
    t0 = span[0] if start is None else max(span[0], float(start))
    t1 = span[1] if end is None else min(span[1], float(end))
    if t1 < t0 or (start is not None and start > span[1]):
        raise ValueError(f"the window {start if start is not None else span[0]:g}-"
                         f"{end if end is not None else span[1]:g} s holds nothing of the bag "
                         f"(its joint states span {span[0]:.2f}-{span[1]:.2f} s)")
    n = int(np.floor((t1 - t0) * fps / speed + 1e-9)) + 1
    return t0 + np.arange(n) * (speed / fps)



# ----------------------------------------------------------------------------------------------
# Overlays
# ----------------------------------------------------------------------------------------------
def path_segments(p: Array, on: NDArray[np.bool_], t: Array, step: float = TRACE_STEP,
                  brk: float = TRACE_BREAK) -> tuple[Array, Array, Array]:
    """A polyline decimated to about one segment per ``step`` of travel, only where ``on``,
    broken at jumps longer than ``brk``.

    Parameters
    ----------
    p : ndarray, shape (N, 3)
        Points, m.
    on : ndarray of bool, shape (N,)
        Which points belong to the path.
    t : ndarray, shape (N,)
        Their times, s.

    Returns
    -------
    a, b : ndarray, shape (S, 3)
        Segment ends, m.
    t_end : ndarray, shape (S,)
        The time of each segment's end ``b``, s (non-decreasing).
    """
    a_out, b_out, t_out = [], [], []
    last = None  # index of the last kept point of the current run
    for i in range(len(p)):
        if not on[i]:
            last = None
        elif last is None or np.linalg.norm(p[i] - p[i - 1]) > brk:
            last = i  # a run starts (after the air, or after a jump)
        elif np.linalg.norm(p[i] - p[last]) >= step:
            a_out.append(p[last])
            b_out.append(p[i])
            t_out.append(t[i])
            last = i
    if not a_out:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    return np.array(a_out), np.array(b_out), np.array(t_out)


def _budget(a: Array, b: Array, n: int) -> tuple[Array, Array]:
    """At most ``n`` segments: every k-th joined end to end where they touch (a coarser line)."""
    if len(a) <= n:
        return a, b
    k = int(np.ceil(len(a) / max(n, 1)))
    starts = np.arange(0, len(a), k)
    ends = np.minimum(starts + k - 1, len(a) - 1)
    # Keep the breaks: a merged segment spans only consecutive, touching segments.
    out_a, out_b = [], []
    for s, e in zip(starts, ends):
        j = s
        for m in range(s + 1, e + 1):
            if not np.allclose(a[m], b[m - 1]):
                out_a.append(a[j])
                out_b.append(b[m - 1])
                j = m
        out_a.append(a[j])
        out_b.append(b[e])
    return np.array(out_a[:n]), np.array(out_b[:n])


def _add_geom(scene: Any, kind: int, width: float, a: Array, b: Array, rgba: tuple[float, ...]) -> bool:
    """Append a connector geom (capsule or arrow) from ``a`` to ``b`` to ``scene``; False if full."""
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return False
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.asarray(rgba, np.float32))
    mujoco.mjv_connector(g, kind, width, np.asarray(a, float), np.asarray(b, float))
    g.emission, g.specular, g.shininess, g.reflectance = 1.0, 0.0, 0.0, 0.0
    g.category = int(mujoco.mjtCatBit.mjCAT_DECOR)
    scene.ngeom += 1
    return True


class CoatingPainter:
    """The coated part's coating ground away by Preston's law as a video goes, drawn as the
    hfield's texture (the colours of :func:`geo_dmp_ros.sim.scene._add_coating_texture`).

    MuJoCo stretches a 2D texture once over an hfield with its columns along +x and its rows
    along -y (row 0 at the hfield's +y edge): measured with a marker texel seen from above. The
    texture is laid out that way here, so the first upload also puts the coating where the
    removal model has it (thick paint on local y > 0).

    Parameters
    ----------
    model : mujoco.MjModel
        The cell's model with its 'coating' texture (changed in place).
    part : str
        A part with a coating.
    tool : str
        The footprint ('disc' or 'pen').
    t, p, axis, fn : ndarray
        Tool samples: time (N,) s, TCP (N, 3) m, tool axis (N, 3), normal force (N,) N.
    kp, contact_n, cell, max_gap : float
        As :func:`geo_dmp_ros.core.removal.preston_removal`, and the map's cell size (m).
    """

    def __init__(self, model: Any, part: str, tool: str, t: Array, p: Array, axis: Array, fn: Array,
                 kp: float = KP_DEFAULT, contact_n: float = DEFAULT_CONTACT_N, cell: float = DEFAULT_CELL,
                 max_gap: float = 0.04) -> None:
        from ..core.parts import get_freeform_part
        from ..sim import scene, workpieces

        self.part = get_freeform_part(part)
        if self.part.coating is None:
            raise ValueError(f"part {part!r} has no coating")
        self.hmap = HeightMap.from_part(self.part, cell)
        self.footprint = get_footprint(tool)
        self.t, self.p, self.axis, self.fn = t, p, axis, fn
        self.kp, self.contact_n, self.max_gap = kp, contact_n, max_gap
        self._next = 0  # first sample not yet ground past
        self.texid = int(model.texture("coating").id)
        n_w, n_h = int(model.tex_width[self.texid]), int(model.tex_height[self.texid])
        if int(model.tex_nchannel[self.texid]) != 3:
            raise ValueError(f"unexpected coating texture with {model.tex_nchannel[self.texid]} channels")
        adr = int(model.tex_adr[self.texid])
        self._tex = model.tex_data[adr:adr + n_w * n_h * 3]
        self._shape = (n_h, n_w, 3)
        hf = workpieces.heightfield(self.part)
        lx_g, ly_g = np.meshgrid(np.linspace(-hf.size[0], hf.size[0], n_w), np.linspace(hf.size[1], -hf.size[1], n_h))
        hm = self.hmap
        ix = np.rint((lx_g - hm.x[0]) / hm.cell).astype(int)
        iy = np.rint((ly_g - hm.y[0]) / hm.cell).astype(int)
        self._inside = (ix >= 0) & (ix < len(hm.x)) & (iy >= 0) & (iy < len(hm.y))
        self._ix, self._iy = ix[self._inside], iy[self._inside]
        self._paint_rgb, self._putty_rgb = scene.PAINT_RGB, scene.PUTTY_RGB
        self._part_rgb = np.array([0.55, 0.60, 0.68])  # the bare part (the hfield's own colour)
        # Beyond the map (the hfield's margin) the coating as designed.
        self._base = self._colour(1000.0 * self.part.coating.paint_at(lx_g, ly_g), np.ones(lx_g.shape, bool))
        self.removed_volume = 0.0
        self.dirty = True  # the model's texture is not this one yet

    def _colour(self, paint_mm: Array, putty_left: NDArray[np.bool_]) -> NDArray[np.uint8]:
        cover = np.clip(paint_mm / 2.0, 0.0, 1.0)[..., None]  # as the scene: 2 mm and more full black
        rgb = self._putty_rgb * (1.0 - cover) + self._paint_rgb * cover
        rgb = np.where(putty_left[..., None], rgb, self._part_rgb)
        return (255 * rgb).astype(np.uint8)

    def texture(self) -> NDArray[np.uint8]:
        """The coating texture (rows, columns, 3) as the map stands now."""
        hm = self.hmap
        paint0 = hm.initial[self._iy, self._ix, 0]
        putty0 = hm.initial[self._iy, self._ix, 1]
        removed = hm.removed[self._iy, self._ix]
        paint = np.clip(paint0 - removed, 0.0, paint0)
        putty = np.clip(paint0 + putty0 - removed, 0.0, putty0)
        out = self._base.copy()
        out[self._inside] = self._colour(1000.0 * paint, (paint > 1e-6) | (putty > 1e-6))
        return out

    def advance(self, t: float) -> bool:
        """Grind the samples up to time ``t`` (s); True if anything was removed."""
        end = int(np.searchsorted(self.t, t, side="right"))
        if end - self._next < 1 or end < 2:
            return False
        lo = max(self._next - 1, 0)  # the interval from the last sample ground past
        run = preston_removal(self.hmap, self.footprint, self.t[lo:end], self.p[lo:end], self.axis[lo:end],
                              self.fn[lo:end], self.kp, self.contact_n, self.max_gap)
        self._next = end
        self.removed_volume += run.volume
        if run.volume > 0:
            self.dirty = True
        return run.volume > 0

    def upload(self, model: Any, renderer: Any) -> None:
        """Write the current texture into ``model`` and the renderer's GL context (uses the
        ``mujoco.Renderer``'s own context: its ``_gl_context`` and ``_mjr_context``)."""
        import mujoco

        self._tex[:] = self.texture().ravel()
        ctx = getattr(renderer, "_gl_context", None)
        if ctx is not None:
            ctx.make_current()
        mujoco.mjr_uploadTexture(model, renderer._mjr_context, self.texid)
        self.dirty = False


# ----------------------------------------------------------------------------------------------
# Rendering
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VideoResult:
    """What :func:`write_video` made.

    Attributes
    ----------
    path : Path
        The MP4.
    frames : int
        Frames written.
    window : tuple of float
        First and last bag time shown, s.
    fps, speed : float
    clock : str
        What the bag's times are (header stamps or receive times).
    read_s, render_s : float
        Wall time reading the bag and rendering + encoding, s.
    coating : bool
        Whether the coating was ground away in the video.
    removed_mm3 : float
        Coating volume removed up to the last frame's time, mm^3 (0 without coating).
    max_fn : float
        Largest (smoothed) normal force shown, N.
    """

    path: Path
    frames: int
    window: tuple[float, float]
    fps: float
    speed: float
    clock: str
    read_s: float
    render_s: float
    coating: bool
    removed_mm3: float
    max_fn: float


class GrindRenderer:
    """Frames of a grind: the cell at the bag's joint states with the overlays.

    Parameters
    ----------
    gt : GroundTruth
    opts : VideoOptions

    Raises
    ------
    RenderUnavailable
        If no offscreen GL context can be made (naming what to install).
    """

    def __init__(self, gt: GroundTruth, opts: VideoOptions) -> None:
        import mujoco

        from ..sim.render import GL_PACKAGES, RenderUnavailable
        from ..sim.scene import PART_GEOM_GROUP, build_model

        opts.check()
        self.gt, self.opts = gt, opts
        self.model = build_model(opts.part, opts.tool)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in desc.JOINT_NAMES])
        self._cam = int(m.camera(opts.camera).id)
        if opts.quality == "fast":
            m.vis.quality.offsamples = 0  # multisampling costs more than the rendering on a software GL
        backend = os.environ.get("MUJOCO_GL", "")
        try:
            self.renderer = mujoco.Renderer(m, height=opts.height, width=opts.width)
        except Exception as exc:  # the GL loaders raise several types; all mean "no context"
            hint = GL_PACKAGES.get(backend, GL_PACKAGES["egl"])
            raise RenderUnavailable(f"offscreen rendering unavailable (MUJOCO_GL={backend or 'unset'}: {exc}); "
                                    f"install the Debian packages '{hint}' and set MUJOCO_GL=egl") from exc
        self._part_group = np.zeros(6, np.uint8)
        self._part_group[PART_GEOM_GROUP] = 1
        self._geomid = np.zeros(1, np.int32)
        self.arrow_w, self.trace_w, self.setpoint_w = OVERLAY_SIZES[opts.camera]
        # The force shown, smoothed; on the pose samples too, for the path and the coating.
        self.fn_smooth = moving_average(gt.t_wrench, gt.fn, FORCE_WINDOW_S)
        fn_pose = np.interp(gt.t_pose, gt.t_wrench, self.fn_smooth, left=0.0, right=0.0)
        lift = -0.001 * gt.axis  # 1 mm off the surface, so the line shows over it
        self.trace = path_segments(gt.p + lift, gt.grinding(gt.t_pose, fn_pose, opts.contact_n), gt.t_pose)
        if opts.setpoints and len(gt.p_des):
            sa, sb, _ = path_segments(gt.p_des, np.ones(len(gt.p_des), bool), np.arange(len(gt.p_des), dtype=float))
            self.setpoint_path = (sa, sb)
        else:
            self.setpoint_path = (np.zeros((0, 3)), np.zeros((0, 3)))
        self.painter: CoatingPainter | None = None
        if opts.coating and opts.part != "chamfer":
            from ..core.parts import get_freeform_part

            if get_freeform_part(opts.part).coating is not None:
                inside = (gt.t_wrench >= gt.t_pose[0]) & (gt.t_wrench <= gt.t_pose[-1])
                tw = gt.t_wrench[inside]
                p = interp_rows(tw, gt.t_pose, gt.p)
                ax = interp_rows(tw, gt.t_pose, gt.axis)
                ax /= np.linalg.norm(ax, axis=1, keepdims=True)
                self.painter = CoatingPainter(m, opts.part, opts.tool, tw, p, ax, gt.fn[inside], opts.kp,
                                              opts.contact_n, opts.cell)
        self.max_fn = 0.0

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> "GrindRenderer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def force_at(self, t: float) -> float:
        """The smoothed normal force at bag time ``t``, N (0 outside the F/T stream)."""
        return float(np.interp(t, self.gt.t_wrench, self.fn_smooth, left=0.0, right=0.0))

    def _arrow(self, scene: Any, t: float, fn: float) -> None:
        import mujoco

        gt, m, d = self.gt, self.model, self.data
        if fn < ARROW_MIN_N or not (gt.t_pose[0] <= t <= gt.t_pose[-1]):
            return
        p = interp_rows(t, gt.t_pose, gt.p)[0]
        ax = interp_rows(t, gt.t_pose, gt.axis)[0]
        ax /= np.linalg.norm(ax)
        # Beside the tool on the camera's side, standing on the part (a ray down the tool axis).
        v = d.cam_xpos[self._cam] - p
        side = v - (v @ ax) * ax
        norm = np.linalg.norm(side)
        side = side / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
        base = p + ARROW_OFFSET[self.opts.tool] * side
        above = base - 0.1 * ax
        dist = mujoco.mj_ray(m, d, above, ax, self._part_group, 1, -1, self._geomid)
        if 0 <= dist <= 0.2:
            base = above + dist * ax
        tip = base - ax * (fn * self.opts.mm_per_n * 1e-3)
        _add_geom(scene, int(mujoco.mjtGeom.mjGEOM_ARROW), self.arrow_w, base, tip, FORCE_RGBA)

    def frame(self, t: float) -> NDArray[np.uint8]:
        """The RGB picture (height, width, 3) of the cell at bag time ``t`` (s)."""
        import mujoco

        gt, m, d, opts = self.gt, self.model, self.data, self.opts
        d.qpos[self._qadr] = interp_rows(t, gt.t_joints, gt.q)[0]
        mujoco.mj_forward(m, d)
        if self.painter is not None:
            self.painter.advance(t)
            if self.painter.dirty:
                self.painter.upload(m, self.renderer)
        r = self.renderer
        r.update_scene(d, camera=opts.camera)
        scene = r.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = opts.quality == "high"
        fn = self.force_at(t)
        self.max_fn = max(self.max_fn, fn)
        capsule = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
        free = scene.maxgeom - scene.ngeom - _RESERVE_GEOMS
        sa, sb = self.setpoint_path
        ta, tb, tt = self.trace
        done = int(np.searchsorted(tt, t, side="right"))
        n_set = min(len(sa), max(free // 3, 0))
        for a, b in zip(*_budget(sa, sb, n_set)):
            _add_geom(scene, capsule, self.setpoint_w, a, b, SETPOINT_RGBA)
        free = scene.maxgeom - scene.ngeom - _RESERVE_GEOMS
        for a, b in zip(*_budget(ta[:done], tb[:done], max(free, 0))):
            _add_geom(scene, capsule, self.trace_w, a, b, TRACE_RGBA)
        if done and gt.t_pose[0] <= t <= gt.t_pose[-1] and gt.grinding(np.array([t]), np.array([fn]), opts.contact_n)[0]:
            # on to where the tool is now
            now = interp_rows(t, gt.t_pose, gt.p - 0.001 * gt.axis)[0]
            if np.linalg.norm(now - tb[done - 1]) < TRACE_BREAK:
                _add_geom(scene, capsule, self.trace_w, tb[done - 1], now, TRACE_RGBA)
        self._arrow(scene, t, fn)
        img = r.render().copy()
        return _label(img, f"t {t:6.2f} s   fn {fn if abs(fn) >= 0.05 else 0.0:5.1f} N")

    def frames(self, times: Array) -> Iterator[NDArray[np.uint8]]:
        for t in times:
            yield self.frame(float(t))


def _label(img: NDArray[np.uint8], text: str) -> NDArray[np.uint8]:
    """``text`` in the picture's top left corner, white on a dark outline."""
    from PIL import Image, ImageDraw, ImageFont

    pic = Image.fromarray(img)
    size = max(10, img.shape[0] // 24)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        font = ImageFont.load_default()
    ImageDraw.Draw(pic).text((6, 4), text, fill=(255, 255, 255), font=font, stroke_width=1, stroke_fill=(0, 0, 0))
    return np.asarray(pic)


def write_video(gt: GroundTruth | str | os.PathLike[str], out: str | os.PathLike[str], opts: VideoOptions,
                progress: Callable[[int, int], None] | None = None) -> VideoResult:
    """Render ``gt`` (or the bag it names) into the MP4 ``out`` (written whole or not at all).

    Parameters
    ----------
    gt : GroundTruth or path
        The grind, or its bag (read with :func:`read_ground_truth`).
    out : path
        The MP4 to write (its folder is created).
    opts : VideoOptions
    progress : callable, optional
        Called with (frames done, frames in all) after each frame.

    Raises
    ------
    ValueError
        On bad options, a bag without ground truth, or a window outside the bag.
    RenderUnavailable
        Without an offscreen GL context.
    """
    import imageio.v2 as imageio

    opts.check()
    t_read = time.perf_counter()
    if not isinstance(gt, GroundTruth):
        gt = read_ground_truth(gt)
    read_s = time.perf_counter() - t_read
    times = frame_times(gt.span, opts.fps, opts.speed, opts.start, opts.end)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.tmp.mp4")
    t_render = time.perf_counter()
    try:
        with GrindRenderer(gt, opts) as gr:
            writer = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=opts.fps, codec="libx264",
                                        quality=7, pixelformat="yuv420p", macro_block_size=2,
                                        ffmpeg_log_level="error", output_params=["-movflags", "+faststart"])
            try:
                for k, img in enumerate(gr.frames(times)):
                    writer.append_data(img)
                    if progress is not None:
                        progress(k + 1, len(times))
            finally:
                writer.close()
            removed = gr.painter.removed_volume * 1e9 if gr.painter is not None else 0.0
            coating = gr.painter is not None
            max_fn = gr.max_fn
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return VideoResult(out, len(times), (float(times[0]), float(times[-1])), opts.fps, opts.speed, gt.clock, read_s,
                       time.perf_counter() - t_render, coating, removed, max_fn)


__all__ = ["ARROW_MM_PER_N", "CAMERAS", "QUALITIES", "FORCE_RGBA", "GROUND_TRUTH_TOPICS", "SETPOINT_TOPICS", "CoatingPainter",
           "GrindRenderer", "GroundTruth", "VideoOptions", "VideoResult", "default_tool", "frame_times", "path_segments",
           "read_ground_truth", "write_video"]
