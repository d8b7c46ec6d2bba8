"""The simulated craftsman: one :class:`CraftsmanStyle` (how he moves) and every demonstration he makes.

Three kinds of demonstration, all pure functions of their arguments (every random draw from a
seeded generator), none needing ROS or MuJoCo:

Passes for the cell (:func:`raster_pass`, :func:`chamfer_pass`, :func:`make_pass`, :func:`transfer`)
    Desired tool poses and forces in :class:`~geo_dmp_ros.core.demo_pass.Segment` (hover,
    approach, touch, press, the line, release, lift) that the ``demonstrator`` node plays with
    :class:`~geo_dmp_ros.sim.pass_player.PassPlayer`. Style :data:`CELL_STYLE`.
Recorded rasters for the offline surface experiment (:func:`raster_demonstrations`, :func:`line_demonstration`)
    :class:`~geo_dmp_ros.core.demonstration.Demonstration` as a recorder would have taken them,
    sensor noise included. Style :data:`SURFACE_EXPERIMENT_STYLE`.
The chamfer experiment's demonstration (:func:`chamfer_demonstration`)
    The whole C with rests at both ends, a slow lean and a force profile, noisy and noise-free.
    Style :data:`CHAMFER_EXPERIMENT_STYLE`.

Patterns of the cell passes
---------------------------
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
    the pen tilted by :data:`~geo_dmp_ros.core.parts.CHAMFER_TILT_DEG` about the feed from the
    chamfer normal (with the pen along the normal only phi ~225-300 degrees is reachable;
    tilted, all of the C is).

Human-like variation in the cell (:data:`CELL_STYLE`): mean feed drawn in 18-26 mm/s with a
+-25 % wander, clipped to 15-30 mm/s, speeding up over the first and slowing down over the last
10 mm; a lateral wobble of ~1 mm peak; a tilt wobble of 2-3 degrees peak (and 1.5 degrees about
the tool axis); the part's design force map f(x, y) (12 N on the chamfer) with a +-10 % wander.
All wobbles of a cell pass are functions of the distance along the line, so ``speed`` (a factor
on every speed of the pass) rescales time only: the same seed gives the same path at any speed.
The recorded rasters wobble the tool in time instead and add sensor noise (see
:func:`line_demonstration`).

Frames and units: world frame, metres, seconds, newtons; orientations are unit quaternions
wxyz; z_tool points into the part; the desired normal force is what the tool should press with
(positive).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quaternion as quat
from .demo_pass import DemoPass, Segment, min_jerk, sample_times, straight_segment
from .demonstration import Demonstration
from .parts import CHAMFER_PART, CHAMFER_TILT_DEG, FREEFORM_PARTS, ChamferPart, FreeFormPart, get_freeform_part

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


@dataclass(frozen=True)
class CraftsmanStyle:
    """How the simulated craftsman moves (SI units; degrees where named). The defaults are his
    style in the cell (:data:`CELL_STYLE`); each field says which demonstrations read it.
    Speeds and times are those of ``speed = 1``; the cell passes divide times by their
    ``speed`` factor.

    Attributes
    ----------
    feed_speed : tuple of float
        Range of a pass's mean feed speed, m/s (the chamfer experiment moves at its middle).
    feed_limits : tuple of float or None
        Bounds of the instantaneous feed speed, m/s; None: not clipped.
    feed_wobble : float
        Relative amplitude of the pace's wander along the line.
    feed_wobble_periods : tuple of float
        Range of the periods of the pace's wander, m of the line.
    ramp_floor, ramp_gain, ramp_exponent : float
        The speed-up at the start and the slow-down at the end of a line: the feed is scaled
        by ``min(1, ramp_floor + ramp_gain * (d / ramp_length) ** ramp_exponent)``, d the
        distance from the line's start (or end).
    ramp_length : tuple of float
        The ramp's length scale at the start and at the end of the line, m.
    rest : float
        Rest at each end of the chamfer experiment's demonstration, s.
    lateral_wobble : tuple of float
        Range of the peak sideways deviation from the line, m.
    lateral_wobble_periods : tuple of float
        Range of the periods of the sideways wobble, m of the line.
    tilt_wobble_deg : tuple of float
        Range of the peak tilt of the tool axis off the design orientation, degrees.
    yaw_wobble_deg : float
        Peak turn about the tool axis, degrees.
    force_variation : float
        Peak relative deviation of the pressing force from the design force (cell passes).
    force_drift : float
        Peak slow additive variation of the pressing force, N (recorded rasters).
    chamfer_force : float
        Design normal force on the chamfer in the cell, N.
    position_noise : float
        Standard deviation of a recorded position on each axis, m.
    orientation_noise_deg : float
        Standard deviation of a recorded orientation about each axis, degrees (chamfer experiment).
    force_noise : float
        Standard deviation of a recorded force, N.
    rate : float
        Sampling rate of the segments, or recording rate of a demonstration, Hz.
    clearance : float
        Hover distance above the start and end points along the tool axis, m (cell passes).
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
    pass_spacing : float
        Step-over between the lines of a recorded raster, m.
    repeats : int
        Demonstrations of every line of a recorded raster.
    edge_margin : float
        Distance of a recorded raster's outermost lines from the part's edge in y, m.
    end_margin : float
        Distance of a recorded raster's line ends from the part's edge in x, m.
    """

    feed_speed: tuple[float, float] = (0.018, 0.026)
    feed_limits: tuple[float, float] | None = (0.015, 0.030)
    feed_wobble: float = 0.25
    feed_wobble_periods: tuple[float, float] = (0.03, 0.10)
    ramp_floor: float = 0.15
    ramp_gain: float = 0.85
    ramp_exponent: float = 0.5
    ramp_length: tuple[float, float] = (0.01, 0.01)
    rest: float = 0.0
    lateral_wobble: tuple[float, float] = (0.0008, 0.0012)
    lateral_wobble_periods: tuple[float, float] = (0.05, 0.20)
    tilt_wobble_deg: tuple[float, float] = (2.0, 3.0)
    yaw_wobble_deg: float = 1.5
    force_variation: float = 0.10
    force_drift: float = 0.0
    chamfer_force: float = 12.0
    position_noise: float = 0.0
    orientation_noise_deg: float = 0.0
    force_noise: float = 0.0
    rate: float = 125.0
    clearance: float = 0.03
    approach_speed: float = 0.03
    touch_gap: float = 0.002
    touch_time: float = 0.6
    touch_force: float = 2.5
    press_time: float = 0.4
    release_time: float = 0.25
    lift_speed: float = 0.04
    travel_speed: float = 0.1
    pass_spacing: float = 0.02
    repeats: int = 2
    edge_margin: float = 0.02
    end_margin: float = 0.005

    def __post_init__(self) -> None:
        ranges = ["feed_speed", "lateral_wobble", "tilt_wobble_deg", "feed_wobble_periods", "lateral_wobble_periods",
                  "ramp_length"]
        if self.feed_limits is not None:
            ranges.append("feed_limits")
        for name in ranges:
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi or not np.isfinite(hi):
                raise ValueError(f"CraftsmanStyle.{name}: expected 0 <= low <= high, got {(lo, hi)}")
        if self.feed_limits is not None and self.feed_limits[0] <= 0:
            raise ValueError("CraftsmanStyle.feed_limits: the lower bound must be > 0 m/s")
        positive = ("chamfer_force", "clearance", "approach_speed", "touch_time", "touch_force", "press_time",
                    "release_time", "lift_speed", "travel_speed", "rate", "ramp_floor", "ramp_gain", "ramp_exponent",
                    "pass_spacing")
        for name in positive:
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"CraftsmanStyle.{name} must be > 0, got {getattr(self, name)}")
        if min(*self.feed_wobble_periods, *self.lateral_wobble_periods, *self.ramp_length) <= 0:
            raise ValueError("CraftsmanStyle: feed_wobble_periods, lateral_wobble_periods and ramp_length must be > 0 m")
        if not 0 <= self.feed_wobble < 1 or not 0 <= self.force_variation < 1:
            raise ValueError("CraftsmanStyle: feed_wobble and force_variation must be in [0, 1)")
        if not 0 <= self.touch_gap < self.clearance:
            raise ValueError("CraftsmanStyle: need 0 <= touch_gap < clearance")
        for name in ("rest", "force_drift", "position_noise", "orientation_noise_deg", "force_noise",
                     "yaw_wobble_deg", "edge_margin", "end_margin"):
            if not float(getattr(self, name)) >= 0:
                raise ValueError(f"CraftsmanStyle.{name} must be >= 0, got {getattr(self, name)}")
        if int(self.repeats) != self.repeats or self.repeats < 1:
            raise ValueError(f"CraftsmanStyle.repeats must be a positive integer, got {self.repeats}")

    def replace(self, **changes: object) -> CraftsmanStyle:
        """This style with the fields in ``changes`` replaced (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def noise_free(self) -> CraftsmanStyle:
        """This style without sensor noise (the same random draws, all zero)."""
        return self.replace(position_noise=0.0, orientation_noise_deg=0.0, force_noise=0.0)


#: The craftsman in the cell: the passes the ``demonstrator`` plays.
CELL_STYLE = CraftsmanStyle()
#: The craftsman of the offline surface experiment: a faster, looser hand, recorded with noise,
#: a one-way raster of lines 20 mm apart, each demonstrated twice.
SURFACE_EXPERIMENT_STYLE = CraftsmanStyle(
    feed_speed=(0.025, 0.04), feed_limits=None, feed_wobble=0.3, feed_wobble_periods=(0.045, 0.12),
    ramp_floor=0.15, ramp_gain=1.0, ramp_exponent=1.0, ramp_length=(0.02, 0.03),
    lateral_wobble=(0.002, 0.003), tilt_wobble_deg=(2.0, 3.0), yaw_wobble_deg=2.0, force_variation=0.0,
    force_drift=0.5, position_noise=3e-4, force_noise=0.5, rate=125.0,
    pass_spacing=0.02, repeats=2, edge_margin=0.02, end_margin=0.005,
)
#: The craftsman of the chamfer experiment: 25 mm/s along the C, 0.5 s rests, recorded at 1 kHz.
CHAMFER_EXPERIMENT_STYLE = CraftsmanStyle(
    feed_speed=(0.025, 0.025), rest=0.5, position_noise=0.0002, orientation_noise_deg=0.3, force_noise=0.5,
    rate=1000.0,
)


# ----------------------------------------------------------------------------------------------
# Building blocks
# ----------------------------------------------------------------------------------------------
def _smooth_signal(rng: np.random.Generator, x: Array, periods: tuple[float, float], n: int = 3) -> Array:
    """Sum of ``n`` sinusoids of x (N,) with random amplitudes in [0.5, 1], random periods in
    ``periods`` (units of x) and random phases; (N,)."""
    out = np.zeros_like(x, dtype=float)
    for _ in range(n):
        out += rng.uniform(0.5, 1.0) * np.sin(2 * np.pi * x / rng.uniform(*periods) + rng.uniform(0, 2 * np.pi))
    return out


def _smooth_noise(rng: np.random.Generator, x: Array, periods: tuple[float, float], n: int = 3) -> Array:
    """:func:`_smooth_signal` scaled to a peak of exactly 1 over the samples (0 if constant)."""
    out = _smooth_signal(rng, x, periods, n)
    peak = float(np.max(np.abs(out))) if out.size else 0.0
    return out / peak if peak > 0 else out


def _scaled_to_peak(sig: Array, peak: float) -> Array:
    """``sig`` scaled to the peak ``peak`` over its samples (unchanged if 0)."""
    m = float(np.max(np.abs(sig)))
    return sig * (peak / m) if m > 0 else sig


def _speed_ramp(s: Array, length: float, style: CraftsmanStyle) -> Array:
    """The factor (N,) on the feed at arc positions ``s`` (N,) m of a ``length`` m line: the
    style's speed-up from the start and slow-down to the end, 1 in between."""
    k = style.ramp_exponent
    up = style.ramp_floor + style.ramp_gain * (np.clip(s, 0.0, None) / style.ramp_length[0]) ** k
    down = style.ramp_floor + style.ramp_gain * (np.clip(length - s, 0.0, None) / style.ramp_length[1]) ** k
    return np.minimum(1.0, np.minimum(up, down))


def _feed_times(s: Array, v_mean: float, pace: Array, length: float, style: CraftsmanStyle,
                speed: float = 1.0) -> Array:
    """Times t(s) (N,) s the craftsman takes to reach arc positions ``s`` (N,) m on [0, length]:
    the feed ``v_mean`` m/s times ``pace`` (N,), clipped to the style's ``feed_limits``, ramped
    in and out (:func:`_speed_ramp`), times ``speed``; t = int ds / v (trapezoids)."""
    v = v_mean * pace
    if style.feed_limits is not None:
        v = np.clip(v, *style.feed_limits)
    v = v * _speed_ramp(s, length, style) * speed
    dt = np.diff(s) * 0.5 * (1.0 / v[1:] + 1.0 / v[:-1])
    return np.concatenate([[0.0], np.cumsum(dt)])


# ----------------------------------------------------------------------------------------------
# Passes for the cell
# ----------------------------------------------------------------------------------------------
def _contact_pass(
    rng: np.random.Generator,
    length: float,
    speed: float,
    style: CraftsmanStyle,
    path: Callable[[Array, Array], tuple[Array, Array, Array]],
) -> Segment:
    """The ``pass`` segment: ``path(s, lateral)`` -> (p (N, 3), q_design (N, 4), fn_design (N,))."""
    n_grid = max(50, int(np.ceil(length / 2e-4)) + 1)  # 0.2 mm grid for t(s)
    s_grid = np.linspace(0.0, length, n_grid)
    v_mean = rng.uniform(*style.feed_speed)
    pace = 1.0 + style.feed_wobble * _smooth_noise(rng, s_grid, style.feed_wobble_periods)
    t_grid = _feed_times(s_grid, v_mean, pace, length, style, speed)
    t = sample_times(float(t_grid[-1]), style.rate)
    s = np.interp(t, t_grid, s_grid)
    lateral = rng.uniform(*style.lateral_wobble) * _smooth_noise(rng, s, style.lateral_wobble_periods)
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
    approach = straight_segment("approach", p_a + c * back_a, p_a + gap * back_a, q_a, 0.0,
                                (c - gap) / style.approach_speed / speed, rate)
    f_touch = min(style.touch_force, f_a)
    touch = straight_segment("touch", p_a + gap * back_a, p_a, q_a, f_touch, style.touch_time / speed, rate, wait=True)
    press = straight_segment("press", p_a, p_a, q_a, (f_touch, f_a), style.press_time / speed, rate)
    release = straight_segment("release", p_b, p_b, q_b, (f_b, 0.0), style.release_time / speed, rate)
    lift = straight_segment("lift", p_b, p_b + c * back_b, q_b, 0.0, c / style.lift_speed / speed, rate)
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
    style: CraftsmanStyle = CELL_STYLE,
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
    top = ff.top_z()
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
    style: CraftsmanStyle = CELL_STYLE,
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
    top = part.top_z + style.clearance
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
    style: CraftsmanStyle = CELL_STYLE,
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
             speed: float = 1.0, style: CraftsmanStyle = CELL_STYLE) -> Segment | None:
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
    t = sample_times(duration, style.rate)
    u = min_jerk(t / duration)
    d = u * length
    p = np.column_stack([np.interp(d, cum, way[:, i]) for i in range(3)])
    q = quat.slerp(qa, qb, u)
    return Segment("transfer", t, p, q, np.zeros(len(t)), wait_to_arrive=True)


def hold(p: ArrayLike, q: ArrayLike, style: CraftsmanStyle = CELL_STYLE) -> Segment:
    """Stay at pose (p, q) until the tool is there and at rest (a one-cycle ``transfer`` that
    waits to arrive: see :class:`~geo_dmp_ros.sim.pass_player.PassPlayer`)."""
    pp = np.tile(np.asarray(p, float), (2, 1))
    qq = np.tile(quat.as_quaternions(q, "q"), (2, 1))
    return Segment("transfer", np.array([0.0, 1.0 / style.rate]), pp, qq, np.zeros(2), wait_to_arrive=True)


# ----------------------------------------------------------------------------------------------
def line_demonstration(part: FreeFormPart, rng: np.random.Generator, y_line: float, x0: float, x1: float,
                       style: CraftsmanStyle = SURFACE_EXPERIMENT_STYLE) -> Demonstration:
    """One recorded pass along +x from ``x0`` to ``x1`` m at world y = ``y_line`` m.

    The pace wanders with the distance along the line and ramps in and out
    (:func:`_feed_times`), the hand wobbles sideways with the distance and tilts and turns the
    tool with time, the force is the part's design force with a slow drift; the recording adds
    position and force noise at ``style.rate``. The tool is held along the design normal with
    the feed direction as x (z_tool into the part).

    Parameters
    ----------
    part : FreeFormPart
    rng : numpy.random.Generator
        Source of every random draw (advanced by the call).
    y_line, x0, x1 : float
        The line, world, m.
    style : CraftsmanStyle

    Returns
    -------
    Demonstration
        Samples at ``style.rate`` Hz from t = 0 (and the line's end), p (N, 3) m, q (N, 4) wxyz,
        fn (N,) N.
    """
    v0 = rng.uniform(*style.feed_speed)
    length = x1 - x0
    # The pace wanders with the distance travelled and ramps in and out; t(s) = int ds / v(s).
    s_fine = np.linspace(0.0, length, max(int(length / 2e-4), 10) + 1)
    mod = np.mean([np.sin(2 * np.pi * s_fine / rng.uniform(*style.feed_wobble_periods) + rng.uniform(0.0, 2 * np.pi))
                   for _ in range(2)], axis=0)
    t_fine = _feed_times(s_fine, v0, 1.0 + style.feed_wobble * mod, length, style)
    t_arr = np.arange(0.0, t_fine[-1], 1.0 / style.rate)
    t_arr = np.append(t_arr, t_fine[-1]) if t_fine[-1] - t_arr[-1] > 1e-6 else t_arr
    s_arr = np.interp(t_arr, t_fine, s_fine)
    x = x0 + s_arr
    y = y_line + _scaled_to_peak(_smooth_signal(rng, s_arr, style.lateral_wobble_periods),
                                 rng.uniform(*style.lateral_wobble))
    p = part.point(x, y) + rng.normal(0.0, style.position_noise, (len(s_arr), 3))
    wob = np.stack([_smooth_signal(rng, t_arr, (0.8, 3.0)) for _ in range(3)], axis=1)
    tilt_peak = float(np.max(np.linalg.norm(wob[:, :2], axis=1)))
    wob[:, :2] *= np.radians(rng.uniform(*style.tilt_wobble_deg)) / tilt_peak
    wob[:, 2] = _scaled_to_peak(wob[:, 2], np.radians(style.yaw_wobble_deg))
    q = quat.multiply(part.design_orientation(x, y), quat.exp(0.5 * wob))
    f = (part.force(x, y) + rng.normal(0.0, style.force_noise, len(s_arr))
         + _scaled_to_peak(_smooth_signal(rng, t_arr, (2.0, 5.0), 2), style.force_drift))
    return Demonstration.from_arrays(t_arr, p, q, f)


def raster_demonstrations(part: FreeFormPart, rng: np.random.Generator,
                          style: CraftsmanStyle = SURFACE_EXPERIMENT_STYLE) -> list[Demonstration]:
    """The craftsman's recorded raster over ``part``: one-way lines along +x every
    ``style.pass_spacing`` m in y, centred on the part, ``style.edge_margin`` from its edges in y
    and ``style.end_margin`` in x, each demonstrated ``style.repeats`` times
    (:func:`line_demonstration`, in order from ``rng``)."""
    xc, yc, _ = part.center
    hx, hy = part.half_size
    lines = np.arange(-hy + style.edge_margin, hy - style.edge_margin + 1e-9, style.pass_spacing)
    lines -= lines.mean()
    return [line_demonstration(part, rng, yc + yl, xc - hx + style.end_margin, xc + hx - style.end_margin, style)
            for yl in lines for _ in range(style.repeats)]


# ----------------------------------------------------------------------------------------------
# The chamfer experiment's demonstration
# ----------------------------------------------------------------------------------------------
def chamfer_demonstration(part: ChamferPart = CHAMFER_PART, style: CraftsmanStyle = CHAMFER_EXPERIMENT_STYLE,
                          seed: int = 7) -> tuple[Demonstration, Demonstration]:
    """The whole C-shaped chamfer edge, recorded with sensor noise, and its noise-free version.

    The pen presses along the chamfer normal; the craftsman rests ``style.rest`` s at each end
    and moves at the middle of ``style.feed_speed`` on average, with a smooth start and stop
    and a wandering pace; his lean varies slowly along the edge (part of the path, not noise)
    and the force follows a profile (15 N, +-4 N, 3 N more past 55 % of the edge). The noisy
    copy adds ``position_noise``, ``orientation_noise_deg`` and ``force_noise``.

    Parameters
    ----------
    part : ChamferPart
    style : CraftsmanStyle
        Reads ``feed_speed``, ``rest``, ``rate`` and the three noise levels.
    seed : int
        Seed of the sensor noise.

    Returns
    -------
    noisy, clean : Demonstration
        Samples at ``style.rate`` Hz, p (N, 3) m, q (N, 4) wxyz, fn (N,) N.
    """
    rng = np.random.default_rng(seed)
    arc = part.radius * part.sweep
    mean_speed = 0.5 * (style.feed_speed[0] + style.feed_speed[1])
    rest_s = style.rest
    t_move = arc / mean_speed
    dt = 1.0 / style.rate
    t = np.arange(0.0, t_move + 2 * rest_s + dt / 2, dt)
    tau = np.clip((t - rest_s) / t_move, 0.0, 1.0)
    # Human-like speed: smooth start and stop, and a wandering pace in between.
    envelope = np.sin(np.pi * tau) ** 0.5
    pace = 1.0 + 0.35 * np.sin(2 * np.pi * 1.3 * tau + 0.5) + 0.2 * np.sin(2 * np.pi * 3.1 * tau + 1.1)
    rate = envelope * pace * ((tau > 0) & (tau < 1))
    prog = np.cumsum(rate)
    prog /= prog[-1]
    phi = part.phi_start + part.sweep * prog
    p = part.edge_point(phi)
    # The craftsman's lean varies slowly along the edge (part of the path, not noise).
    lean = 4.0 * np.sin(2.0 * np.pi * prog) + 2.0 * np.sin(5.0 * np.pi * prog)
    q = part.design_orientation(phi)
    q = quat.multiply(q, quat.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.deg2rad(lean)))
    q = quat.multiply(q, quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.deg2rad(3.0 * np.sin(3 * np.pi * prog))))
    q = quat.make_continuous(q)
    ramp = np.clip(prog / 0.05, 0, 1) * np.clip((1 - prog) / 0.05, 0, 1)
    fn = ramp * (15.0 + 4.0 * np.sin(2 * np.pi * 1.5 * prog) + 3.0 * (prog > 0.55))
    clean = Demonstration.from_arrays(t, p, q, fn)
    noise_rot = rng.normal(0.0, np.deg2rad(style.orientation_noise_deg), size=(len(t), 3))
    q_noisy = quat.multiply(quat.exp(0.5 * noise_rot), q)
    noisy = Demonstration.from_arrays(
        t, p + rng.normal(0.0, style.position_noise, size=p.shape), q_noisy,
        fn + rng.normal(0.0, style.force_noise, size=fn.shape)
    )
    return noisy, clean
