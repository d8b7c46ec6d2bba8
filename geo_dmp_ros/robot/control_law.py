"""The grinding control law: desired pose and normal force -> joint impedance set-point.

A pure function of the measured state, the Jacobian and the targets (:func:`control_step`),
so it works with any 7-joint arm model and any rate; the caller computes FK and Jacobians
(:class:`geo_dmp_ros.robot.kinematics.RobotModel` or another model) and keeps the returned
:class:`LawState`.

What one step does (period ``dt``, 125 Hz in the node):

1. **Admittance along the tool axis.** A normal offset ``offset`` (m, along +z of the desired
   tool frame, i.e. into the part) integrates the force error:
   d offset/dt = clip(k_a (fn_d - fn), -v_approach, v_approach). Out of contact the error is
   fn_d, so the tool approaches at ``approach_speed``; in contact the offset settles where the
   measured force equals the desired one. Contact is detected at ``contact_force`` and lost
   after ``release_time`` below ``release_force`` (a dip shorter than that, e.g. the tip
   crossing a facet edge, keeps the force reference and its feedforward: dropping them for one
   cycle pulls the tool millimetres off the part and restarts the touch-down ramp).
2. **Compliance compensation.** The arm is a spring (joint stiffness K): pressing with force F
   needs the set-point ahead of the joints by K^-1 J^T F. The force reference (ramped from the
   contact threshold to fn_d over ``ff_ramp_time`` after contact; the admittance regulates to
   the same ramp) is fed forward this way, so the tool is not deflected off the path by its
   own pressing. Where the surface normal is not along the tool axis (the pen, tilted 30
   degrees from the chamfer's normal for reach) the part also pushes back across the axis,
   tan(tilt) fn (0.58 fn on the chamfer), which the arm's lateral compliance (about 0.4 mm/N)
   and the slow tangential integral alone turn into millimetres of sideways drift whenever the
   force changes. So F also carries the measured reaction's direction across the tool axis:
   F = fn_ref (z + c), c the measured across-axis force per newton of normal force (low-passed
   over ``lateral_ff_time``, bounded by ``lateral_ff_max_ratio``). Friction is kept out of c:
   the measured force's component along the measured sliding velocity (where kinetic friction
   acts; the contact normal is across it) is removed, and c is only updated while the tool
   slides faster than ``lateral_ff_min_speed`` and presses with at least ``contact_force``
   (held otherwise: a static friction force fed forward would be positive feedback during
   stick). The magnitude is the reference's, never the measured force's (fed forward along
   the axis, that would be positive feedback too).
3. **Tangential tracking.** An integral with a small dead band on the measured tangential
   position error removes what the model does not know (friction, damping lag).
4. **Differential IK.** The kinematic reference ``q_ref`` moves towards the commanded pose
   (desired pose + offset + tangential correction) by one damped least-squares step per cycle,
   the redundant degree of freedom pulled towards a posture in the null space.
5. **Limits.** Cartesian speed (linear and angular) of the commanded pose and joint speed
   are clipped. A measured normal force above ``max_force``, a measured TCP speed above
   ``max_cartesian_speed``, the joint-limit margin, an offset beyond ``max_offset`` (no
   surface where one was expected), or a caller's :func:`trip` (a watchdog) put the law in
   FAULT: a **safe retract**. It stops following targets, ramps the force feedforward out over
   ``retract_ramp_time``, lifts the reference along -z_tool at ``retract_speed`` by
   ``lift_distance`` (further while it still feels contact, up to ``max_offset`` more), then
   holds. Every step of the retract is as smooth as a normal one (no set-point jump). Only a
   new :func:`initial_state` leaves FAULT.

Frames and units: world frame; positions m, rotation matrices (3, 3), forces N; fn is the
force the tool presses along +z_tool (positive in contact).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import IntEnum

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


class Phase(IntEnum):
    """Where the law is: FREE (no force wanted: pose tracking), APPROACH (force wanted, not in
    contact yet), CONTACT (force regulated), FAULT (a limit broke: stopped)."""

    FREE = 0
    APPROACH = 1
    CONTACT = 2
    FAULT = 3


@dataclass(frozen=True)
class LawParams:
    """Gains and limits of :func:`control_step` (units in the names' docs).

    Attributes
    ----------
    dt : float
        Control period, s.
    stiffness : ndarray, shape (7,)
        Joint stiffness K of the impedance the set-point drives, N m/rad.
    admittance_gain : float
        k_a, m/(N s): offset speed per newton of force error.
    approach_speed : float
        Largest offset speed (approach and release), m/s.
    contact_force, release_force : float
        Contact detection hysteresis on the measured normal force, N.
    release_time : float
        How long the measured force must stay below ``release_force`` before contact counts as
        lost, s (0: at once).
    ff_ramp_time : float
        Time to ramp the force feedforward in after contact, s.
    tangential_gain : float
        Integral gain on the tangential position error, 1/s.
    tangential_deadband : float
        Tangential error below which the integral rests, m.
    max_tangential_correction : float
        Bound of the tangential correction, m.
    max_offset : float
        Largest normal offset, m; beyond it -> FAULT (no surface found).
    max_force : float
        Measured normal force that trips FAULT, N.
    max_speed, max_angular_speed : float
        Cartesian speed limits of the commanded pose (clipped), m/s and rad/s.
    max_cartesian_speed : float
        Measured TCP speed that trips FAULT (a safe retract), m/s; above ``max_speed``.
    joint_margin : float
        Distance to keep from the joint limits, rad; crossing it -> FAULT.
    retract_speed : float
        Lift-off speed along -z_tool in FAULT, m/s.
    retract_ramp_time : float
        Time to ramp the force feedforward from its value at the fault to zero, s.
    lift_distance : float
        How far the retract lifts the reference along -z_tool, m (0: only ramp the force out;
        the law lifts further while it still feels contact).
    ik_damping : float
        Damping of the least-squares step.
    posture_gain : float
        Null-space pull towards the posture per cycle (0..1).
    lateral_ff_gain : float
        Fraction (0..1) of the measured across-axis reaction direction fed forward with the
        force reference (0: along the tool axis only).
    lateral_ff_time : float
        Low-pass time constant of that direction, s.
    lateral_ff_max_ratio : float
        Bound of the across-axis force per newton of normal force fed forward (the tangent of
        the largest contact-normal tilt from the tool axis it compensates).
    lateral_ff_min_speed : float
        Measured TCP speed below which that direction is held (static friction), m/s; without
        a measured velocity it is always updated.
    """

    dt: float = 0.008
    stiffness: Array = field(default_factory=lambda: np.full(7, 1500.0))
    admittance_gain: float = 0.002
    approach_speed: float = 0.01
    contact_force: float = 2.0
    release_force: float = 0.5
    release_time: float = 0.024
    ff_ramp_time: float = 0.3
    tangential_gain: float = 4.0
    tangential_deadband: float = 5e-5
    max_tangential_correction: float = 0.005
    max_offset: float = 0.03
    max_force: float = 60.0
    max_speed: float = 0.25
    max_angular_speed: float = 1.0
    max_cartesian_speed: float = 0.5
    joint_margin: float = np.deg2rad(3.0)
    retract_speed: float = 0.05
    retract_ramp_time: float = 0.03
    lift_distance: float = 0.01
    ik_damping: float = 0.01
    posture_gain: float = 0.02
    lateral_ff_gain: float = 1.0
    lateral_ff_time: float = 0.04
    lateral_ff_max_ratio: float = 1.0
    lateral_ff_min_speed: float = 0.002

    def __post_init__(self) -> None:
        k = np.broadcast_to(np.asarray(self.stiffness, float), (7,)).copy()
        object.__setattr__(self, "stiffness", k)
        positive = ("dt", "admittance_gain", "approach_speed", "contact_force", "ff_ramp_time",
                    "max_offset", "max_force", "max_speed", "max_angular_speed", "max_cartesian_speed",
                    "retract_speed", "retract_ramp_time")
        for name in positive:
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"LawParams.{name} must be > 0, got {getattr(self, name)}")
        if not np.all(k > 0):
            raise ValueError(f"LawParams.stiffness must be > 0, got {k}")
        if not 0 <= self.release_force < self.contact_force < self.max_force:
            raise ValueError("LawParams: need 0 <= release_force < contact_force < max_force")
        if not 0 <= self.posture_gain <= 1 or self.tangential_deadband < 0:
            raise ValueError("LawParams: posture_gain in [0, 1] and tangential_deadband >= 0")
        if not 0 <= self.lift_distance <= 0.1 or not 0 <= self.joint_margin < 0.5:
            raise ValueError("LawParams: lift_distance in [0, 0.1] m and joint_margin in [0, 0.5) rad")
        if not 0 <= self.release_time <= 1.0:
            raise ValueError("LawParams: release_time in [0, 1] s")
        if (not 0 <= self.lateral_ff_gain <= 1 or not self.lateral_ff_time > 0
                or not 0 <= self.lateral_ff_max_ratio <= 3 or self.lateral_ff_min_speed < 0):
            raise ValueError("LawParams: need lateral_ff_gain in [0, 1], lateral_ff_time > 0 s, "
                             "lateral_ff_max_ratio in [0, 3] and lateral_ff_min_speed >= 0 m/s")


@dataclass(frozen=True)
class LawState:
    """What the law carries from one step to the next.

    Attributes
    ----------
    q_ref : ndarray, shape (7,)
        Kinematic reference: joints that place the TCP at the commanded pose, rad.
    offset : float
        Normal offset along the desired tool z, m.
    tangential : ndarray, shape (3,)
        Tangential position correction, world, m.
    phase : Phase
    contact_time : float
        Time since contact was detected, s.
    below_release : float
        How long the measured force has been below ``release_force`` while in CONTACT, s.
    fault : str
        Why the law stopped ('' unless FAULT).
    ff_force : float
        Normal force fed forward through the compliance in the last step, N.
    fault_ff : float
        ``ff_force`` when FAULT began (the retract ramps it out from there), N.
    lift : float
        How far the retract has lifted the reference so far, m.
    lateral : ndarray, shape (3,)
        The across-axis reaction direction fed forward: the force the arm pushes across the
        tool axis per newton of normal force (filtered), world.
    """

    q_ref: Array
    offset: float = 0.0
    tangential: Array = field(default_factory=lambda: np.zeros(3))
    phase: Phase = Phase.FREE
    contact_time: float = 0.0
    fault: str = ""
    ff_force: float = 0.0
    fault_ff: float = 0.0
    lift: float = 0.0
    lateral: Array = field(default_factory=lambda: np.zeros(3))
    below_release: float = 0.0


@dataclass(frozen=True)
class Measured:
    """Measured state and the kinematics the caller computed for this step.

    Attributes
    ----------
    q : ndarray, shape (7,)
        Measured joints, rad.
    p, rot : ndarray, shapes (3,), (3, 3)
        TCP pose from FK of q, world.
    fn : float
        Measured normal force, N (positive: the tool presses).
    force_world : ndarray, shape (3,)
        Measured force the environment exerts on the tool, world, N.
    p_ref, rot_ref, jac_ref : ndarray, shapes (3,), (3, 3), (6, 7)
        TCP pose and world-aligned Jacobian at the state's q_ref.
    v : ndarray, shape (3,), optional
        Measured TCP linear velocity, world, m/s (None: the speed limit is not checked).
    """

    q: Array
    p: Array
    rot: Array
    fn: float
    force_world: Array
    p_ref: Array
    rot_ref: Array
    jac_ref: Array
    v: Array | None = None


@dataclass(frozen=True)
class Targets:
    """Desired TCP pose (p (3,) m, rot (3, 3)) and normal force fn (N, >= 0)."""

    p: Array
    rot: Array
    fn: float


@dataclass(frozen=True)
class StepInfo:
    """Diagnostics of one step: phase, force error (N), normal offset (m), whether a speed
    limit clipped the motion, and the fault message."""

    phase: Phase
    force_error: float
    offset: float
    speed_limited: bool
    fault: str


def initial_state(q: ArrayLike) -> LawState:
    """A fresh law state holding the measured joints ``q`` (7,) rad."""
    arr = np.asarray(q, float)
    if arr.shape != (7,) or not np.isfinite(arr).all():
        raise ValueError(f"initial_state: expected 7 finite joint values, got {arr!r}")
    return LawState(q_ref=arr.copy())


def trip(state: LawState, reason: str) -> LawState:
    """Put the law in FAULT (a safe retract starts at the next :func:`control_step`).

    For callers' watchdogs (e.g. the set-point stream stopped while pressing). A state already
    in FAULT keeps its first reason.
    """
    if state.phase == Phase.FAULT:
        return state
    if not reason:
        raise ValueError("trip: a reason is required")
    return replace(state, phase=Phase.FAULT, fault=reason, fault_ff=state.ff_force, lift=0.0)


def is_safe(state: LawState, params: LawParams) -> bool:
    """Whether a FAULT retract has finished: the feedforward is out and the lift is done."""
    return (state.phase == Phase.FAULT and state.ff_force <= 0.0
            and state.lift >= params.lift_distance - 1e-12)


def limit_fault(meas: Measured, params: LawParams) -> str:
    """Why the measurement breaks a limit that trips FAULT ('' if none): the normal force above
    ``max_force`` or the TCP speed above ``max_cartesian_speed``."""
    if meas.fn > params.max_force:
        return f"normal force {meas.fn:.1f} N above the limit {params.max_force:.0f} N"
    if meas.v is not None:
        speed = float(np.sqrt(meas.v @ meas.v))
        if speed > params.max_cartesian_speed:
            return f"TCP speed {speed:.2f} m/s above the limit {params.max_cartesian_speed:.2f} m/s"
    return ""


def check_targets(targets: Targets, params: LawParams) -> None:
    """Refuse targets that are not finite or ask for an unsafe force (ValueError)."""
    if np.shape(targets.p) != (3,) or not np.isfinite(targets.p).all():
        raise ValueError(f"desired position: expected 3 finite values (m), got {targets.p!r}")
    rot = np.asarray(targets.rot)
    if rot.shape != (3, 3) or not np.isfinite(rot).all() or np.abs(rot.T @ rot - np.eye(3)).max() > 1e-6:
        raise ValueError("desired orientation: expected a finite rotation matrix")
    if not np.isfinite(targets.fn) or targets.fn < 0 or targets.fn >= params.max_force:
        raise ValueError(f"desired normal force {targets.fn} N outside [0, {params.max_force}) N")


def control_step(
    meas: Measured,
    targets: Targets,
    state: LawState,
    params: LawParams,
    q_min: Array,
    q_max: Array,
    qd_max: Array,
    posture: Array,
) -> tuple[Array, LawState, StepInfo]:
    """One control cycle.

    Parameters
    ----------
    meas : Measured
    targets : Targets
        Validated with :func:`check_targets` here (ValueError if bad); ignored in FAULT.
    state : LawState
    params : LawParams
    q_min, q_max, qd_max : ndarray, shape (7,)
        Joint position limits (rad) and speed limits (rad/s).
    posture : ndarray, shape (7,)
        Preferred joints for the null space, rad.

    Returns
    -------
    q_set : ndarray, shape (7,)
        Joint impedance set-point, rad: finite and inside the limits shrunk by the margin.
    state : LawState
    info : StepInfo
    """
    dt = params.dt
    fn = float(meas.fn)
    z_ref = meas.rot_ref[:, 2]
    s = state

    if s.phase != Phase.FAULT:
        reason = limit_fault(meas, params)
        if reason:
            s = trip(s, reason)
    if s.phase == Phase.FAULT:
        return _fault_step(meas, s, params, q_min, q_max, fn, targets.fn)
    check_targets(targets, params)

    # 1. Phase and admittance.
    want_force = targets.fn > 0
    phase, contact_time, below = s.phase, s.contact_time, 0.0
    if not want_force:
        phase, contact_time = Phase.FREE, 0.0
    elif fn >= params.contact_force:
        contact_time = contact_time + dt if phase == Phase.CONTACT else 0.0
        phase = Phase.CONTACT
    elif phase == Phase.CONTACT and fn >= params.release_force:
        contact_time += dt
    elif phase == Phase.CONTACT and s.below_release + dt < params.release_time - 1e-9:
        # A momentary dip (a facet edge, a bump, noise): still in contact.
        contact_time, below = contact_time + dt, s.below_release + dt
    else:
        phase, contact_time = Phase.APPROACH, 0.0
    # Force reference: ramped in from the contact threshold after contact, so that the
    # feedforward and the admittance agree and the first touch does not overshoot.
    ramp = min(contact_time / params.ff_ramp_time, 1.0) if phase == Phase.CONTACT else 0.0
    fn_ref = max(params.contact_force + ramp * (targets.fn - params.contact_force), 0.0) if want_force else 0.0
    if want_force:
        rate = params.admittance_gain * ((fn_ref if phase == Phase.CONTACT else targets.fn) - fn)
    else:
        # No force wanted: release the offset back to the desired pose.
        rate = -np.sign(s.offset) * min(abs(s.offset) / dt, params.approach_speed)
    rate = min(max(rate, -params.approach_speed), params.approach_speed)
    offset = s.offset + rate * dt
    if offset > params.max_offset:
        s = trip(s, f"no contact within {params.max_offset * 1e3:.0f} mm of the desired pose")
        return _fault_step(meas, s, params, q_min, q_max, fn, targets.fn)

    # 2. Feedforward of the force reference through the joint compliance: along the tool axis,
    # and across it as the measured reaction's direction says (a contact normal off the axis).
    z_d = targets.rot[:, 2]
    lateral = _lateral_direction(meas, fn, phase, s.lateral, params)
    ff = fn_ref if phase == Phase.CONTACT else 0.0
    f_push = _push(ff, z_ref, lateral, params)  # what the tool exerts on the part

    # 3. Tangential correction from the measured position error; a dead band keeps static
    # friction (stick) from winding the integral up into a hunting limit cycle. It stays across
    # the current tool axis (the admittance owns the axis): the tool turns along the path (270
    # degrees on the chamfer), and a correction kept in the world frame would tilt into the
    # axis and lift the tool off the part (or press it in) while the admittance is not in
    # charge (no force wanted, approaching).
    tangential = s.tangential - (s.tangential @ z_d) * z_d
    if phase != Phase.APPROACH:
        e = targets.p - meas.p
        e_t = e - (e @ z_d) * z_d
        norm_e = float(np.sqrt(e_t @ e_t))
        if norm_e > params.tangential_deadband:
            e_t = e_t * (1.0 - params.tangential_deadband / norm_e)
            tangential = tangential + params.tangential_gain * dt * e_t
        norm = float(np.sqrt(tangential @ tangential))
        if norm > params.max_tangential_correction:
            tangential = tangential * (params.max_tangential_correction / norm)

    # 4. Commanded pose, speed limits, one damped least-squares step.
    p_cmd = targets.p + offset * z_d + tangential
    dp = p_cmd - meas.p_ref
    dw = pin.log3(targets.rot @ meas.rot_ref.T)
    limited = False
    lin, ang = float(np.sqrt(dp @ dp)), float(np.sqrt(dw @ dw))
    if lin > params.max_speed * dt:
        dp, limited = dp * (params.max_speed * dt / lin), True
    if ang > params.max_angular_speed * dt:
        dw, limited = dw * (params.max_angular_speed * dt / ang), True
    jac = meas.jac_ref
    jt_inv = jac.T @ np.linalg.inv(jac @ jac.T + params.ik_damping**2 * np.eye(6))
    dq = jt_inv @ np.concatenate([dp, dw])
    dq += (np.eye(7) - jt_inv @ jac) @ (params.posture_gain * (posture - s.q_ref))
    scale = float(np.max(np.abs(dq) / (qd_max * dt)))
    if scale > 1.0:
        dq, limited = dq / scale, True
    q_ref = s.q_ref + dq
    lo, hi = q_min + params.joint_margin, q_max - params.joint_margin
    if not ((q_ref >= lo).all() and (q_ref <= hi).all()):
        j = int(np.argmax(np.maximum(lo - q_ref, q_ref - hi)))
        s = trip(s, f"joint {j + 1} would come within {np.rad2deg(params.joint_margin):.1f} deg of its limit")
        return _fault_step(meas, s, params, q_min, q_max, fn, targets.fn)

    q_set = q_ref + (jac.T @ np.concatenate([f_push, np.zeros(3)])) / params.stiffness
    q_set = _safe_set_point(q_set, q_min, q_max, params.joint_margin)
    new = LawState(q_ref, offset, tangential, phase, contact_time, "", ff, lateral=lateral, below_release=below)
    return q_set, new, StepInfo(phase, targets.fn - fn if want_force else 0.0, offset, limited, "")


def _push(ff: float, z: Array, lateral: Array, params: LawParams) -> Array:
    # The force fed forward: ff along the tool axis z and ff times the reaction's direction
    # across it (kept across the current axis: a direction held while the tool turned).
    across = lateral - (lateral @ z) * z
    return ff * (z + params.lateral_ff_gain * across)


def _lateral_direction(meas: Measured, fn: float, phase: Phase, lateral: Array, params: LawParams) -> Array:
    # The measured reaction across the tool axis per newton of normal force, as the arm must
    # push it (minus the environment's force on the tool), without its part along the sliding
    # velocity (kinetic friction), bounded and low-passed; held while not pressing with at
    # least the contact threshold or while the tool does not slide (static friction).
    if phase != Phase.CONTACT or fn < params.contact_force or params.lateral_ff_gain <= 0.0:
        return lateral
    push = -np.asarray(meas.force_world, float)
    if meas.v is not None:
        v = np.asarray(meas.v, float)
        speed = float(np.sqrt(v @ v))
        if speed < params.lateral_ff_min_speed:
            return lateral
        v = v / speed
        push = push - (push @ v) * v
    z_m = meas.rot[:, 2]
    across = push - (push @ z_m) * z_m
    ratio = across / fn
    norm = float(np.sqrt(ratio @ ratio))
    if norm > params.lateral_ff_max_ratio:
        ratio = ratio * (params.lateral_ff_max_ratio / norm)
    a = min(params.dt / params.lateral_ff_time, 1.0)
    return lateral + a * (ratio - lateral)


def _fault_step(meas: Measured, s: LawState, params: LawParams, q_min: Array, q_max: Array,
                fn: float, fn_d: float) -> tuple[Array, LawState, StepInfo]:
    # The safe retract: ignore the targets, ramp the force feedforward out, lift the reference
    # along -z_tool by lift_distance (further while contact is still felt), then hold.
    dt = params.dt
    jac = meas.jac_ref
    z_ref = meas.rot_ref[:, 2]
    rate = max(s.fault_ff, params.contact_force) / params.retract_ramp_time
    ff = max(s.ff_force - rate * dt, 0.0)
    q_ref, lift = s.q_ref, s.lift
    still_pressing = fn > params.release_force and lift < params.lift_distance + params.max_offset
    if lift < params.lift_distance or still_pressing:
        dz = params.retract_speed * dt
        if not still_pressing:
            dz = min(dz, params.lift_distance - lift)
        step = np.concatenate([-dz * z_ref, np.zeros(3)])
        q_ref = q_ref + jac.T @ np.linalg.solve(jac @ jac.T + params.ik_damping**2 * np.eye(6), step)
        lift += dz
    q_ref = _safe_set_point(q_ref, q_min, q_max, 0.0)
    push = _push(ff, z_ref, s.lateral, params)  # ramped out as a whole: no jump
    q_set = q_ref + (jac.T @ np.concatenate([push, np.zeros(3)])) / params.stiffness
    q_set = _safe_set_point(q_set, q_min, q_max, 0.0)
    new = replace(s, q_ref=q_ref, phase=Phase.FAULT, ff_force=ff, lift=lift)
    return q_set, new, StepInfo(Phase.FAULT, fn_d - fn, s.offset, False, s.fault)


def _safe_set_point(q_set: Array, q_min: Array, q_max: Array, margin: float) -> Array:
    # The last gate before a joint command: finite and inside the limits, always.
    if not np.isfinite(q_set).all():
        raise ValueError(f"control law produced a non-finite set-point {q_set}")
    return np.minimum(np.maximum(q_set, q_min + margin), q_max - margin)
