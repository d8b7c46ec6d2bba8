"""The simulated craftsman: human-like demonstration passes as desired tool poses and forces.

A pass is what a person does with the tool: hover above the start, come down (approach, no
force asked), touch lightly (wait until the contact is felt), press, grind along the line at an
uneven pace with a slightly wandering hand and pressure, ease off and lift. It is given as a
sequence of :class:`Segment` (time-stamped desired TCP poses, wxyz quaternions, and desired
normal force) in a :class:`DemoPass`; :class:`PassPlayer` plays one against measured feedback
(it waits for contact before the pass starts and gives up when contact or tracking is lost),
one call per control cycle, so the ``demonstrator`` node and ROS-free tests drive the cell the
same way.

Patterns
--------
``raster`` (:func:`raster_pass`, free-form parts)
    Parallel lines along ``x`` or ``y`` (boustrophedon: every other line runs backwards), a
    step-over apart, covering the part's demonstrable rectangle shrunk by ``margin`` and clipped
    to the arm's comfortable reach (the part's world x range in :data:`RASTER_X_RANGE`: closer
    to the base joint 4 nears its limit). The tool is held along the design normal with x_tool
    along +x world on every line (a disc grinder is symmetric about its axis, and the
    orientation field stays consistent across lines). The ridge's crease is too sharp for the
    cell's controller at these speeds (the disc jumps over it): prefer gentle or curved.
``chamfer`` (:func:`chamfer_pass`, the C-shaped part)
    The whole C in one pass (increasing phi), :data:`CHAMFER_END_MARGIN_DEG` short of each end,
    the pen tilted by :data:`CHAMFER_TILT_DEG` about the feed from the chamfer normal (with the
    pen along the normal only phi ~225-300 degrees is reachable; tilted, all of the C is).

Human-like variation (:class:`CraftsmanStyle`; every random draw from a seeded generator, so a
pass is a pure function of its arguments): mean feed drawn in 18-26 mm/s with a +-25 % wander,
clipped to 15-30 mm/s, speeding up over the first and slowing down over the last 10 mm; a
lateral wobble of ~1 mm peak; a tilt wobble of 2-3 degrees peak (and 1.5 degrees about the
tool axis); the part's design force map f(x, y) (12 N on the chamfer) with a +-10 % wander.
All wobbles are functions of the distance along the line, so ``speed`` (a factor on every
speed of the pass) rescales time only: the same seed gives the same path at any speed.

Frames and units: world frame, metres, seconds, newtons; z_tool points into the part; the
desired normal force is what the tool should press with (positive).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..core import quaternion as quat
from ..core.demonstration import Demonstration
from ..core.parts import CHAMFER_PART, CHAMFER_TILT_DEG, FREEFORM_PARTS, ChamferPart, FreeFormPart, get_freeform_part

Array = NDArray[np.float64]

PATTERNS = ("raster", "chamfer")
DIRECTIONS = ("x", "y")
#: The chamfer pass stops this far short of each end of the C, degrees of arc.
CHAMFER_END_MARGIN_DEG = 3.0
#: World x range (m) of each part's raster, the arm's comfortable reach: closer to the base
#: joint 4 nears its limit (IK along the lines with the tilt wobble: 4-6 degrees from it at
#: x = 0.48-0.54 on the curved part's front slope, 6-8 degrees at x = 0.50 on the others);
#: the ridge's far corners are beyond reach. Other parts use :data:`DEFAULT_RASTER_X_RANGE`.
RASTER_X_RANGE: dict[str, tuple[float, float]] = {
    "gentle": (0.52, 0.75), "curved": (0.56, 0.75), "coated": (0.56, 0.75), "ridge": (0.52, 0.71),
}
DEFAULT_RASTER_X_RANGE = (0.54, 0.72)
#: Segment names, in the order a pass (with an optional transfer first) plays them.
SEGMENT_NAMES = ("transfer", "approach", "touch", "press", "pass", "release", "lift")


@dataclass(frozen=True)
class CraftsmanStyle:
    """How the craftsman moves (SI units; degrees where named). Speeds and times are those of
    ``speed = 1``; the generators divide times by their ``speed`` factor.

    Attributes
    ----------
    feed_speed : tuple of float
        Range of a pass's mean feed speed, m/s.
    feed_limits : tuple of float
        Bounds of the instantaneous feed speed, m/s.
    feed_wobble : float
        Relative amplitude of the pace's wander.
    ramp_length : float
        Distance over which the craftsman speeds up at the start and slows down at the end, m.
    lateral_wobble : tuple of float
        Range of the peak sideways deviation from the line, m.
    tilt_wobble_deg : tuple of float
        Range of the peak tilt of the tool axis off the design orientation, degrees.
    yaw_wobble_deg : float
        Peak turn about the tool axis, degrees.
    force_variation : float
        Peak relative deviation of the pressing force from the design force.
    chamfer_force : float
        Design normal force on the chamfer, N.
    clearance : float
        Hover distance above the start and end points along the tool axis, m.
    approach_speed : float
        Mean speed of coming down from the hover pose (no force asked), m/s.
    touch_gap : float
        Distance above the surface where the approach ends and a light touch is asked for, m.
    touch_time : float
        Time to close the touch gap, s.
    touch_force : float
        Force asked for while touching, N: the controller closes the gap at k_a times this
        (5 mm/s at 2.5 N), so the first contact is soft.
    press_time : float
        Time to build the force up from the touch to the pass's first value, s.
    release_time : float
        Time to ease the force off at the end of the line, s.
    lift_speed : float
        Mean speed of lifting back to the hover distance, m/s.
    travel_speed : float
        Mean speed of a transfer in the air, m/s.
    rate : float
        Sampling rate of the segments, Hz.
    """

    feed_speed: tuple[float, float] = (0.018, 0.026)
    feed_limits: tuple[float, float] = (0.015, 0.030)
    feed_wobble: float = 0.25
    ramp_length: float = 0.01
    lateral_wobble: tuple[float, float] = (0.0008, 0.0012)
    tilt_wobble_deg: tuple[float, float] = (2.0, 3.0)
    yaw_wobble_deg: float = 1.5
    force_variation: float = 0.10
    chamfer_force: float = 12.0
    clearance: float = 0.03
    approach_speed: float = 0.03
    touch_gap: float = 0.002
    touch_time: float = 0.6
    touch_force: float = 2.5
    press_time: float = 0.4
    release_time: float = 0.25
    lift_speed: float = 0.04
    travel_speed: float = 0.05
    rate: float = 125.0

    def __post_init__(self) -> None:
        for name in ("feed_speed", "feed_limits", "lateral_wobble", "tilt_wobble_deg"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi or not np.isfinite(hi):
                raise ValueError(f"CraftsmanStyle.{name}: expected 0 <= low <= high, got {(lo, hi)}")
        if self.feed_limits[0] <= 0:
            raise ValueError("CraftsmanStyle.feed_limits: the lower bound must be > 0 m/s")
        positive = ("ramp_length", "chamfer_force", "clearance", "approach_speed", "touch_time",
                    "touch_force", "press_time", "release_time", "lift_speed", "travel_speed", "rate")
        for name in positive:
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"CraftsmanStyle.{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.feed_wobble < 1 or not 0 <= self.force_variation < 1:
            raise ValueError("CraftsmanStyle: feed_wobble and force_variation must be in [0, 1)")
        if not 0 <= self.touch_gap < self.clearance:
            raise ValueError("CraftsmanStyle: need 0 <= touch_gap < clearance")


# ----------------------------------------------------------------------------------------------
# Segments and passes
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Segment:
    """One stretch of desired tool poses and force, sampled in time from 0.

    Attributes
    ----------
    name : str
        One of :data:`SEGMENT_NAMES`.
    t : ndarray, shape (N,)
        Time from the segment's start, s, strictly increasing, t[0] = 0.
    p : ndarray, shape (N, 3)
        Desired TCP position, world, m.
    q : ndarray, shape (N, 4)
        Desired TCP orientation, unit quaternions wxyz, sign-continuous.
    fn : ndarray, shape (N,)
        Desired normal force, N (>= 0).
    wait_for_contact : bool
        Whether the player holds the last sample, after the segment's time, until the measured
        force reaches the last desired force (the craftsman feels the contact before moving).
    wait_to_arrive : bool
        Whether the player holds the last sample, after the segment's time, until the measured
        position is there (a transfer ends where the pass begins, however slow the arm was).
    """

    name: str
    t: Array
    p: Array
    q: Array
    fn: Array
    wait_for_contact: bool = False
    wait_to_arrive: bool = False

    def __post_init__(self) -> None:
        t = np.asarray(self.t, float)
        n = len(t)
        if self.name not in SEGMENT_NAMES:
            raise ValueError(f"segment name {self.name!r} is not one of {SEGMENT_NAMES}")
        if n < 2 or t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ValueError(f"segment {self.name}: t must start at 0 and increase (>= 2 samples)")
        if np.shape(self.p) != (n, 3) or np.shape(self.q) != (n, 4) or np.shape(self.fn) != (n,):
            raise ValueError(f"segment {self.name}: expected p (N, 3), q (N, 4), fn (N,) with N = {n}")
        for name in ("p", "q", "fn"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"segment {self.name}: {name} contains NaN or inf")
        if np.any(np.asarray(self.fn) < 0):
            raise ValueError(f"segment {self.name}: desired force must be >= 0")
        object.__setattr__(self, "q", quat.make_continuous(quat.as_quaternions(self.q, f"segment {self.name} q")))

    @property
    def duration(self) -> float:
        """Nominal duration, s."""
        return float(self.t[-1])

    def sample(self, t: float) -> tuple[Array, Array, float]:
        """Desired (p (3,), q (4,) wxyz, fn) at time ``t`` s (clamped to the segment): linear in
        position and force, spherical between the neighbouring orientations."""
        tt = min(max(float(t), 0.0), self.duration)
        k = int(np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, len(self.t) - 2))
        u = (tt - self.t[k]) / (self.t[k + 1] - self.t[k])
        p = self.p[k] + u * (self.p[k + 1] - self.p[k])
        q = quat.slerp(self.q[k], self.q[k + 1], u)
        fn = float(self.fn[k] + u * (self.fn[k + 1] - self.fn[k]))
        return p, q, fn


@dataclass(frozen=True)
class DemoPass:
    """A demonstration pass: hover -> approach -> touch -> press -> pass -> release -> lift.

    Attributes
    ----------
    part : str
        Scene part name.
    pattern : str
        ``raster`` or ``chamfer``.
    index : int
        Line of the raster (0 for the chamfer).
    segments : tuple of Segment
    description : str
        One line for logs (line, direction, speed).
    travel_height : float
        World z that clears the part with the hover distance to spare, m (for transfers).
    """

    part: str
    pattern: str
    index: int
    segments: tuple[Segment, ...]
    description: str
    travel_height: float

    def segment(self, name: str) -> Segment:
        """The segment called ``name`` (KeyError if the pass has none)."""
        for seg in self.segments:
            if seg.name == name:
                return seg
        raise KeyError(name)

    @property
    def duration(self) -> float:
        """Nominal duration (contact made at once), s."""
        return float(sum(seg.duration for seg in self.segments))

    @property
    def hover_pose(self) -> tuple[Array, Array]:
        """(p, q) where the pass begins: the hover pose above the start of the line."""
        first = self.segments[0]
        return first.p[0].copy(), first.q[0].copy()

    @property
    def end_pose(self) -> tuple[Array, Array]:
        """(p, q) where the pass ends: the hover pose above the end of the line."""
        last = self.segments[-1]
        return last.p[-1].copy(), last.q[-1].copy()

    def nominal(self) -> Demonstration:
        """The whole pass as one Demonstration of desired values (contact made at once)."""
        ts, ps, qs, fs = [], [], [], []
        t0 = 0.0
        for k, seg in enumerate(self.segments):
            sl = slice(1, None) if k else slice(None)  # segments share their end samples
            ts.append(seg.t[sl] + t0)
            ps.append(seg.p[sl])
            qs.append(seg.q[sl])
            fs.append(seg.fn[sl])
            t0 += seg.duration
        return Demonstration.from_arrays(np.concatenate(ts), np.concatenate(ps), np.concatenate(qs),
                                         np.concatenate(fs))


# ----------------------------------------------------------------------------------------------
# Building blocks
# ----------------------------------------------------------------------------------------------
def _smooth_noise(rng: np.random.Generator, x: Array, periods: tuple[float, float], n: int = 3) -> Array:
    """Sum of ``n`` sinusoids of x with random periods in ``periods`` and random phases,
    scaled to a peak of exactly 1 over the samples (0 if constant)."""
    out = np.zeros_like(x, dtype=float)
    for _ in range(n):
        out += rng.uniform(0.5, 1.0) * np.sin(2 * np.pi * x / rng.uniform(*periods) + rng.uniform(0, 2 * np.pi))
    peak = float(np.max(np.abs(out))) if out.size else 0.0
    return out / peak if peak > 0 else out


def _min_jerk(u: Array) -> Array:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def _times(duration: float, rate: float) -> Array:
    n = max(2, int(np.ceil(duration * rate)) + 1)
    return np.linspace(0.0, duration, n)


def _straight(name: str, p0: Array, p1: Array, q: Array | tuple[Array, Array], fn: float | tuple[float, float],
              duration: float, rate: float, wait: bool = False) -> Segment:
    """A min-jerk straight move from p0 to p1 (orientation q, or slerped between two), force
    constant or linear between two values."""
    t = _times(duration, rate)
    s = _min_jerk(t / duration)
    p = p0 + s[:, None] * (p1 - p0)
    if isinstance(q, tuple):
        qq = quat.slerp(q[0], q[1], s)
    else:
        qq = np.broadcast_to(q, (len(t), 4)).copy()
    f0, f1 = fn if isinstance(fn, tuple) else (fn, fn)
    f = f0 + (t / duration) * (f1 - f0)
    return Segment(name, t, p, qq, f, wait)


def _feed_profile(rng: np.random.Generator, length: float, speed: float, style: CraftsmanStyle,
                  n_grid: int) -> tuple[Array, Array]:
    """Arc positions s (n_grid,) on [0, length] and the times t(s) a person takes to get there."""
    s = np.linspace(0.0, length, n_grid)
    v_mean = rng.uniform(*style.feed_speed)
    pace = 1.0 + style.feed_wobble * _smooth_noise(rng, s, (0.03, 0.10))
    v = np.clip(v_mean * pace, *style.feed_limits)
    # Speed up over the first ramp_length, slow down over the last (v ~ sqrt(distance)).
    r = style.ramp_length
    ramp = np.minimum(1.0, 0.15 + 0.85 * np.sqrt(np.minimum(s, length - s).clip(0) / r))
    v = v * ramp * speed
    dt = np.diff(s) * 0.5 * (1.0 / v[1:] + 1.0 / v[:-1])
    return s, np.concatenate([[0.0], np.cumsum(dt)])


def _contact_pass(
    rng: np.random.Generator,
    length: float,
    speed: float,
    style: CraftsmanStyle,
    path: Callable[[Array, Array], tuple[Array, Array, Array]],
) -> Segment:
    """The ``pass`` segment: ``path(s, lateral)`` -> (p (N, 3), q_design (N, 4), fn_design (N,))."""
    n_grid = max(50, int(np.ceil(length / 2e-4)) + 1)  # 0.2 mm grid for t(s)
    s_grid, t_grid = _feed_profile(rng, length, speed, style, n_grid)
    t = _times(float(t_grid[-1]), style.rate)
    s = np.interp(t, t_grid, s_grid)
    lateral = rng.uniform(*style.lateral_wobble) * _smooth_noise(rng, s, (0.05, 0.20))
    p, q_design, f_design = path(s, lateral)
    # Tilt about the tool's x and y axes (peak norm drawn in the style's range) and a little yaw.
    tilt = np.stack([_smooth_noise(rng, s, (0.06, 0.20)) for _ in range(2)], axis=1)
    tilt *= np.deg2rad(rng.uniform(*style.tilt_wobble_deg)) / max(float(np.max(np.linalg.norm(tilt, axis=1))), 1e-12)
    yaw = np.deg2rad(style.yaw_wobble_deg) * _smooth_noise(rng, s, (0.06, 0.20))
    rot = np.column_stack([tilt, yaw])
    q = quat.multiply(q_design, quat.exp(0.5 * rot))
    fn = f_design * (1.0 + style.force_variation * _smooth_noise(rng, s, (0.04, 0.15)))
    return Segment("pass", t, p, q, fn)


def _frame_segments(pass_seg: Segment, speed: float, style: CraftsmanStyle) -> tuple[Segment, ...]:
    """Approach, touch, press, the pass, release and lift around a contact pass, along the tool
    axis."""
    rate = style.rate
    p_a, q_a, f_a = pass_seg.p[0], pass_seg.q[0], float(pass_seg.fn[0])
    p_b, q_b, f_b = pass_seg.p[-1], pass_seg.q[-1], float(pass_seg.fn[-1])
    back_a = -quat.rotate(q_a, [0.0, 0.0, 1.0])
    back_b = -quat.rotate(q_b, [0.0, 0.0, 1.0])
    c, gap = style.clearance, style.touch_gap
    approach = _straight("approach", p_a + c * back_a, p_a + gap * back_a, q_a, 0.0,
                         (c - gap) / style.approach_speed / speed, rate)
    f_touch = min(style.touch_force, f_a)
    touch = _straight("touch", p_a + gap * back_a, p_a, q_a, f_touch, style.touch_time / speed, rate, wait=True)
    press = _straight("press", p_a, p_a, q_a, (f_touch, f_a), style.press_time / speed, rate)
    release = _straight("release", p_b, p_b, q_b, (f_b, 0.0), style.release_time / speed, rate)
    lift = _straight("lift", p_b, p_b + c * back_b, q_b, 0.0, c / style.lift_speed / speed, rate)
    return (approach, touch, press, pass_seg, release, lift)


def _check_common(speed: float, seed: int) -> None:
    if not (np.isfinite(speed) and 0.1 <= speed <= 10.0):
        raise ValueError(f"speed must be a factor in [0.1, 10], got {speed}")
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")


# ----------------------------------------------------------------------------------------------
# Raster over a free-form part
# ----------------------------------------------------------------------------------------------
def raster_region(part: FreeFormPart, margin: float = 0.02,
                  x_range: tuple[float, float] | None = None) -> tuple[float, float, float, float]:
    """World rectangle (x0, x1, y0, y1) the raster covers: the part's demonstrable rectangle
    shrunk by ``margin`` (m), clipped to the world x range ``x_range`` (default: the part's
    entry in :data:`RASTER_X_RANGE`).

    Raises
    ------
    ValueError
        If the margin is negative or leaves nothing.
    """
    if not margin >= 0:
        raise ValueError(f"margin must be >= 0 m, got {margin}")
    lo, hi = RASTER_X_RANGE.get(part.name, DEFAULT_RASTER_X_RANGE) if x_range is None else x_range
    xc, yc, _ = part.center
    hx, hy = part.half_size
    x0, x1 = max(xc - hx + margin, lo), min(xc + hx - margin, hi)
    y0, y1 = yc - hy + margin, yc + hy - margin
    if x1 - x0 < 0.02 or y1 - y0 < 0.02:
        raise ValueError(f"margin {margin} m leaves less than 20 mm of part {part.name!r} to demonstrate")
    return x0, x1, y0, y1


def raster_lines(part: FreeFormPart, n_passes: int, step_over: float = 0.0, direction: str = "x",
                 margin: float = 0.02, x_range: tuple[float, float] | None = None) -> Array:
    """Start and end (x, y) of every raster line, shape (n_passes, 2, 2), world, m.

    Lines run along ``direction`` across the whole :func:`raster_region`; they are spread over
    its width when ``step_over`` is 0, else ``step_over`` apart about its middle. Line k runs
    forwards (+direction) for even k and backwards for odd k.

    Raises
    ------
    ValueError
        On a bad count, direction or step-over, or lines that would leave the region.
    """
    if int(n_passes) != n_passes or n_passes < 1:
        raise ValueError(f"n_passes must be a positive integer, got {n_passes}")
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
    if not (np.isfinite(step_over) and step_over >= 0):
        raise ValueError(f"step_over must be >= 0 m (0 = spread over the part), got {step_over}")
    x0, x1, y0, y1 = raster_region(part, margin, x_range)
    (f0, f1), (c0, c1) = ((x0, x1), (y0, y1)) if direction == "x" else ((y0, y1), (x0, x1))
    n = int(n_passes)
    if step_over == 0:
        cross = np.full(1, 0.5 * (c0 + c1)) if n == 1 else np.linspace(c0, c1, n)
    else:
        width = (n - 1) * step_over
        if width > (c1 - c0) + 1e-9:
            raise ValueError(f"{n} lines {step_over * 1e3:.1f} mm apart span {width * 1e3:.0f} mm, "
                             f"more than the {(c1 - c0) * 1e3:.0f} mm of part {part.name!r} to cover")
        cross = 0.5 * (c0 + c1) + (np.arange(n) - 0.5 * (n - 1)) * step_over
    out = np.empty((n, 2, 2))
    for k, c in enumerate(cross):
        a, b = (f0, f1) if k % 2 == 0 else (f1, f0)
        out[k] = [[a, c], [b, c]] if direction == "x" else [[c, a], [c, b]]
    return out


def raster_pass(
    part: FreeFormPart | str,
    index: int,
    n_passes: int = 5,
    step_over: float = 0.0,
    direction: str = "x",
    margin: float = 0.02,
    seed: int = 0,
    speed: float = 1.0,
    style: CraftsmanStyle = CraftsmanStyle(),
    x_range: tuple[float, float] | None = None,
) -> DemoPass:
    """Line ``index`` of the raster over a free-form part (see :func:`raster_lines`).

    Parameters
    ----------
    part : FreeFormPart or str
    index : int
        Line, 0 <= index < n_passes.
    n_passes, step_over, direction, margin, x_range
        See :func:`raster_lines` and :func:`raster_region`.
    seed : int
        Seed of the craftsman's variation (with ``index``: each line varies differently).
    speed : float
        Factor on every speed (0.1-10): 2 is a pass twice as fast along the same path.
    style : CraftsmanStyle

    Returns
    -------
    DemoPass

    Raises
    ------
    ValueError
        On an unknown part or any out-of-range argument.
    """
    ff = get_freeform_part(part) if isinstance(part, str) else part
    _check_common(speed, seed)
    lines = raster_lines(ff, n_passes, step_over, direction, margin, x_range)
    if int(index) != index or not 0 <= index < len(lines):
        raise ValueError(f"pass index must be in [0, {len(lines) - 1}], got {index}")
    (a, b) = lines[int(index)]
    rng = np.random.default_rng((int(seed), int(index)))
    length = float(np.linalg.norm(b - a))
    feed = (b - a) / length
    side = np.array([-feed[1], feed[0]])

    def path(s: Array, lateral: Array) -> tuple[Array, Array, Array]:
        xy = a + s[:, None] * feed + lateral[:, None] * side
        x, y = xy[:, 0], xy[:, 1]
        return ff.point(x, y), ff.design_orientation(x, y), ff.force(x, y)

    segs = _frame_segments(_contact_pass(rng, length, speed, style, path), speed, style)
    gx = np.linspace(ff.center[0] - ff.half_size[0], ff.center[0] + ff.half_size[0], 61)
    gy = np.linspace(ff.center[1] - ff.half_size[1], ff.center[1] + ff.half_size[1], 61)
    top = float(np.max(ff.height(*np.meshgrid(gx, gy))))
    sense = "+" if index % 2 == 0 else "-"
    cross_name = "y" if direction == "x" else "x"
    desc = (f"raster line {index + 1}/{n_passes} on {ff.name}: along {sense}{direction} at "
            f"{cross_name} = {a[1] if direction == 'x' else a[0]:.3f} m, {length * 1e3:.0f} mm, speed x{speed:g}")
    return DemoPass(ff.name, "raster", int(index), segs, desc, top + style.clearance)


# ----------------------------------------------------------------------------------------------
# The chamfer
# ----------------------------------------------------------------------------------------------
def chamfer_pass(
    part: ChamferPart = CHAMFER_PART,
    seed: int = 0,
    speed: float = 1.0,
    style: CraftsmanStyle = CraftsmanStyle(),
    tilt_deg: float = CHAMFER_TILT_DEG,
    end_margin_deg: float = CHAMFER_END_MARGIN_DEG,
) -> DemoPass:
    """The chamfer edge of the C in one pass, in the direction of increasing phi.

    Parameters
    ----------
    part : ChamferPart
    seed : int
        Seed of the craftsman's variation.
    speed : float
        Factor on every speed (0.1-10).
    style : CraftsmanStyle
    tilt_deg : float
        Tilt of the pen about the feed from the chamfer normal, degrees.
    end_margin_deg : float
        How far short of each end of the C the pass starts and stops, degrees of arc.

    Returns
    -------
    DemoPass

    Raises
    ------
    ValueError
        On out-of-range arguments.
    """
    _check_common(speed, seed)
    margin = np.deg2rad(end_margin_deg)
    if not 0 <= margin < part.sweep / 2:
        raise ValueError(f"end_margin_deg must be in [0, {np.rad2deg(part.sweep) / 2:.0f}), got {end_margin_deg}")
    rng = np.random.default_rng((int(seed), 0))
    phi0 = part.phi_start + margin
    length = part.radius * (part.sweep - 2 * margin)

    def path(s: Array, lateral: Array) -> tuple[Array, Array, Array]:
        phi = phi0 + s / part.radius
        n, t = part.chamfer_normal(phi), part.tangent(phi)
        across = np.cross(n, t)  # in the chamfer face, across the edge
        p = part.edge_point(phi) + lateral[:, None] * across
        return p, part.design_orientation(phi, tilt_deg), np.full(len(s), style.chamfer_force)

    segs = _frame_segments(_contact_pass(rng, length, speed, style, path), speed, style)
    desc = (f"chamfer edge, phi {np.rad2deg(phi0):.0f} -> {np.rad2deg(phi0 + length / part.radius):.0f} deg, "
            f"{length * 1e3:.0f} mm, pen tilted {tilt_deg:g} deg, speed x{speed:g}")
    top = part.z_edge + 0.5 * part.chamfer + style.clearance
    return DemoPass("chamfer", "chamfer", 0, segs, desc, top)


def make_pass(
    part: str,
    pattern: str = "auto",
    index: int = 0,
    n_passes: int = 5,
    step_over: float = 0.0,
    direction: str = "x",
    margin: float = 0.02,
    seed: int = 0,
    speed: float = 1.0,
    style: CraftsmanStyle = CraftsmanStyle(),
) -> DemoPass:
    """The pass a node asks for by names: ``pattern`` ``raster`` (free-form parts), ``chamfer``
    (the chamfer part), or ``auto`` (whichever fits ``part``). The raster arguments are ignored
    for the chamfer, whose single pass is ``index`` 0.

    Raises
    ------
    ValueError
        On an unknown part or pattern, a pattern that does not fit the part, or bad arguments.
    """
    if pattern not in (*PATTERNS, "auto"):
        raise ValueError(f"pattern must be one of {PATTERNS} or 'auto', got {pattern!r}")
    if part == "chamfer":
        if pattern == "raster":
            raise ValueError("pattern 'raster' needs a free-form part; the chamfer part takes 'chamfer'")
        if int(index) != index or index != 0:
            raise ValueError(f"the chamfer has one pass (index 0), got index {index}")
        return chamfer_pass(CHAMFER_PART, seed, speed, style)
    if part not in FREEFORM_PARTS:
        raise ValueError(f"unknown part {part!r}; parts: {', '.join(FREEFORM_PARTS)}, chamfer")
    if pattern == "chamfer":
        raise ValueError(f"pattern 'chamfer' needs part 'chamfer', got part {part!r}")
    return raster_pass(part, index, n_passes, step_over, direction, margin, seed, speed, style)


def transfer(p0: ArrayLike, q0: ArrayLike, p1: ArrayLike, q1: ArrayLike, travel_height: float,
             speed: float = 1.0, style: CraftsmanStyle = CraftsmanStyle()) -> Segment | None:
    """A move in the air from pose (p0, q0) to (p1, q1): up to ``travel_height`` (if below it),
    across, and down, the orientation turned along the way; None if the poses already agree
    (within 1 mm and 1 degree)."""
    a, b = np.asarray(p0, float), np.asarray(p1, float)
    qa, qb = quat.as_quaternions(q0, "q0"), quat.as_quaternions(q1, "q1")
    if np.linalg.norm(b - a) < 1e-3 and float(quat.angle_error_deg(qa, qb)) < 1.0:
        return None
    z = max(a[2], b[2], travel_height)
    way = np.array([a, [a[0], a[1], z], [b[0], b[1], z], b])
    legs = np.linalg.norm(np.diff(way, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(legs)])
    length = float(cum[-1])
    angle = np.deg2rad(float(quat.angle_error_deg(qa, qb)))
    # Long enough for the path at travel speed and for the turn at 0.5 rad/s.
    duration = max(length / style.travel_speed, angle / 0.5, 0.5) / speed
    t = _times(duration, style.rate)
    u = _min_jerk(t / duration)
    d = u * length
    p = np.column_stack([np.interp(d, cum, way[:, i]) for i in range(3)])
    q = quat.slerp(qa, qb, u)
    return Segment("transfer", t, p, q, np.zeros(len(t)), wait_to_arrive=True)


# ----------------------------------------------------------------------------------------------
# Playing a pass against feedback
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Command:
    """What to send this cycle: desired pose (p (3,), q (4,) wxyz), desired normal force (N),
    and the segment it comes from ('' once the player is finished)."""

    p: Array
    q: Array
    fn: float
    segment: str


@dataclass
class PlayerResult:
    """How a played pass went: ``success``, ``message`` (why it failed, or a summary),
    ``pass_time`` (s from the start of the line to its end), ``total_time`` (s)."""

    success: bool
    message: str
    pass_time: float
    total_time: float


@dataclass
class PassPlayer:
    """Plays a :class:`DemoPass` (optionally after a transfer) one control cycle at a time.

    Call :meth:`step` every cycle with the current time and the latest measurements; send the
    returned :class:`Command`. The player keeps each segment's own timing, except that after a
    ``wait_for_contact`` segment it holds the last sample until the measured force has stayed
    above ``contact_fraction`` of the desired force for ``settle_time``, and after a
    ``wait_to_arrive`` segment until the measured position is within ``arrive_tolerance``. It
    fails (and then lifts the tool along its axis, no force asked) when contact does not come
    within ``contact_timeout``, the tool does not arrive within ``arrive_timeout``, contact is
    lost during the line for ``lost_contact_time``, or the measured position stays more than
    ``max_error`` (in the air ``max_error_air``) from the desired one for ``max_error_time``
    (e.g. the controller stopped in FAULT).

    Attributes
    ----------
    demo_pass : DemoPass
    transfer : Segment or None
        Played first.
    result : PlayerResult or None
        Set when the player is finished.
    """

    demo_pass: DemoPass
    transfer: Segment | None = None
    contact_fraction: float = 0.8
    settle_time: float = 0.2
    contact_timeout: float = 4.0
    release_force: float = 0.5
    lost_contact_time: float = 1.0
    max_error: float = 0.01
    max_error_air: float = 0.05
    max_error_time: float = 1.0
    arrive_tolerance: float = 0.003
    arrive_timeout: float = 5.0
    result: PlayerResult | None = None
    _segments: list[Segment] = field(default_factory=list, init=False, repr=False)
    _k: int = field(default=0, init=False, repr=False)
    _t0: float | None = field(default=None, init=False, repr=False)
    _seg_t0: float = field(default=0.0, init=False, repr=False)
    _settled_since: float | None = field(default=None, init=False, repr=False)
    _lost_since: float | None = field(default=None, init=False, repr=False)
    _far_since: float | None = field(default=None, init=False, repr=False)
    _pass_t0: float | None = field(default=None, init=False, repr=False)
    _pass_time: float = field(default=0.0, init=False, repr=False)
    _failure: str = field(default="", init=False, repr=False)
    _released: int = field(default=-1, init=False, repr=False)
    _last: Command | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self._segments = ([self.transfer] if self.transfer is not None else []) + list(self.demo_pass.segments)

    @property
    def finished(self) -> bool:
        return self.result is not None

    @property
    def segment(self) -> str:
        """Name of the segment being played ('aborting' while lifting after a failure, '' when
        finished)."""
        if self.finished:
            return ""
        if self._failure:
            return "aborting"
        return self._segments[self._k].name

    def step(self, now: float, fn: float | None = None, p: ArrayLike | None = None) -> Command:
        """The command for time ``now`` (s, any monotonic clock) given the measured normal force
        ``fn`` (N) and TCP position ``p`` (3,) m (None while unknown)."""
        if self._t0 is None:
            self._t0 = self._seg_t0 = now
        if self.finished:
            assert self._last is not None
            return Command(self._last.p, self._last.q, 0.0, "")
        while True:
            seg = self._segments[self._k]
            local = now - self._seg_t0
            held = (seg.wait_for_contact or seg.wait_to_arrive) and not self._failure and self._released != self._k
            if local <= seg.duration or held:
                break
            if self._k + 1 == len(self._segments):
                return self._finish(now)
            self._leave(seg.name, self._seg_t0 + seg.duration)
            self._seg_t0 += seg.duration
            self._k += 1
        pd, qd, fd = seg.sample(local)
        if not self._failure:
            self._monitor(seg, now, local, pd, fd, fn, p)
            if self._failure:
                return self.step(now, fn, p)
        if seg.name == "pass" and self._pass_t0 is None:
            self._pass_t0 = now
        self._last = Command(pd, qd, fd, self.segment)
        return self._last

    # -- internals ----------------------------------------------------------------------------
    def _leave(self, name: str, at: float) -> None:
        if name == "pass" and self._pass_t0 is not None:
            self._pass_time = at - self._pass_t0

    def _monitor(self, seg: Segment, now: float, local: float, pd: Array, fd: float,
                 fn: float | None, p: ArrayLike | None) -> None:
        if p is not None:
            err = float(np.linalg.norm(np.asarray(p, float) - pd))
            if err > (self.max_error_air if seg.name in ("transfer", "approach", "lift") else self.max_error):
                self._far_since = now if self._far_since is None else self._far_since
                if now - self._far_since > self.max_error_time:
                    return self._fail(now, f"the tool stayed {err * 1e3:.1f} mm from the desired pose during "
                                           f"{seg.name} (controller in FAULT?)")
            else:
                self._far_since = None
        if seg.wait_for_contact and local > seg.duration:
            if fn is not None and fn >= self.contact_fraction * fd:
                self._settled_since = now if self._settled_since is None else self._settled_since
                if now - self._settled_since >= self.settle_time:
                    self._release(seg, now)  # contact made: the next segment starts now
            else:
                self._settled_since = None
                if local - seg.duration > self.contact_timeout:
                    got = "no force reading" if fn is None else f"{fn:.1f} N"
                    return self._fail(now, f"no contact within {self.contact_timeout:g} s of touching "
                                           f"({got}, {fd:.1f} N asked)")
        if seg.wait_to_arrive and local > seg.duration:
            if p is not None and np.linalg.norm(np.asarray(p, float) - pd) < self.arrive_tolerance:
                self._release(seg, now)
            elif local - seg.duration > self.arrive_timeout:
                return self._fail(now, f"the tool did not arrive at the end of the {seg.name} within "
                                       f"{self.arrive_timeout:g} s")
        if seg.name == "pass":
            if fn is not None and fn < self.release_force:
                self._lost_since = now if self._lost_since is None else self._lost_since
                if now - self._lost_since > self.lost_contact_time:
                    frac = 100.0 * local / seg.duration
                    return self._fail(now, f"contact lost at {frac:.0f} % of the line ({fn:.1f} N)")
            else:
                self._lost_since = None
        return None

    def _release(self, seg: Segment, now: float) -> None:
        # End a held segment now: the next cycle moves on to the next segment.
        self._released = self._k
        self._seg_t0 = now - seg.duration
        self._settled_since = None

    def _fail(self, now: float, why: str) -> None:
        # Give up: drop what is left and lift the tool along its axis from the last command.
        self._failure = why
        if self._pass_t0 is not None and self._segments[self._k].name == "pass":
            self._pass_time = now - self._pass_t0
        src = self._last if self._last is not None else Command(*self._segments[self._k].sample(0.0), "")
        back = -quat.rotate(src.q, [0.0, 0.0, 1.0])
        style = CraftsmanStyle()
        abort = _straight("lift", src.p, src.p + style.clearance * back, src.q, 0.0,
                          style.clearance / style.lift_speed, style.rate)
        self._segments = self._segments[: self._k] + [abort]
        self._k = len(self._segments) - 1
        self._seg_t0 = now

    def _finish(self, now: float) -> Command:
        assert self._t0 is not None
        total = now - self._t0
        if self._failure:
            self.result = PlayerResult(False, self._failure, self._pass_time, total)
        else:
            if any(seg.name == "pass" for seg in self._segments):
                msg = f"{self.demo_pass.description}: line {self._pass_time:.2f} s, whole pass {total:.2f} s"
            else:
                msg = f"{self.demo_pass.description} in {total:.2f} s"
            self.result = PlayerResult(True, msg, self._pass_time, total)
        last = self._segments[-1]
        self._last = Command(last.p[-1].copy(), last.q[-1].copy(), 0.0, "")
        return self._last
