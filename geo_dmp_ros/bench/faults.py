"""Fault injection into a running sim_bridge + impedance_controller pair (for ``geo-dmp bench
faults`` and the multi-process fault tests).

:func:`bridge_process` and :func:`controller_process` are the two nodes as
:class:`~geo_dmp_ros.bench.processes.NodeProcess` children on a given ROS_DOMAIN_ID (the
package configuration, :func:`~geo_dmp_ros.config_paths.config_file`); a
:class:`~geo_dmp_ros.bench.cell_probe.CellProbe` drives and watches them. :class:`Grinder` is
the pressing scene every fault starts from. :func:`run_fault_bench` plays each fault of the
bench and returns one :class:`FaultResult` per fault.
"""
from __future__ import annotations

import signal
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from rcl_interfaces.srv import SetParameters

from ..config_paths import config_file
from ..core import quaternion as quat
from ..robot import model as desc
from .cell_probe import CONTROLLER, CellProbe, Setpoint
from .processes import NodeProcess


# -- the cell's nodes -------------------------------------------------------------------------
def bridge_process(domain_id: int, part: str = "gentle", where: tuple[float, float] = (0.6, 0.05),
                   clearance: float = 0.01, extra: Sequence[str] = ()) -> NodeProcess:
    """A sim_bridge with the tool ``clearance`` m above ``where`` on ``part``."""
    return NodeProcess("sim_bridge", ["--params-file", str(config_file("sim_bridge.yaml")), "-p", f"part:={part}",
                                      "-p", f"start_where:=[{where[0]}, {where[1]}]",
                                      "-p", f"start_clearance:={clearance}", *extra], domain_id)


def controller_process(domain_id: int, extra: Sequence[str] = ()) -> NodeProcess:
    """An impedance_controller with the package configuration plus ``extra`` ros args."""
    return NodeProcess(CONTROLLER, ["--params-file", str(config_file("impedance_controller.yaml")), *extra],
                       domain_id)


# -- scenarios --------------------------------------------------------------------------------
@dataclass
class FaultResult:
    """One row of the fault bench."""

    fault: str
    survived: bool
    lost: str
    detect_ms: float | None = None
    safe_ms: float | None = None
    details: dict[str, Any] = field(default_factory=dict)


def command_stream_ok(cmds: list[tuple[float, float, np.ndarray]], max_step: np.ndarray) -> tuple[bool, str]:
    """Whether joint commands are finite, inside the joint limits, and no joint moves more than
    ``max_step`` (7,) rad per control period between consecutive commands (by their stamps)."""
    if not cmds:
        return True, "no commands"
    q = np.array([c[2] for c in cmds])
    if not np.isfinite(q).all():
        return False, "a non-finite joint command"
    if not ((q >= desc.Q_MIN).all() and (q <= desc.Q_MAX).all()):
        return False, "a joint command outside the joint limits"
    stamps = np.array([c[1] for c in cmds])
    periods = np.maximum(np.round(np.diff(stamps) / 0.008), 1.0)
    steps = np.abs(np.diff(q, axis=0)) / periods[:, None]
    worst = float((steps / max_step).max()) if len(steps) else 0.0
    if worst > 1.0:
        return False, f"a joint command step {worst:.2f} x the bound"
    return True, f"{len(cmds)} commands finite, in limits, largest step {worst:.2f} x the bound"


class Grinder:
    """The pressing scenario every fault starts from: come down from the start pose onto the
    part at 10 mm/s and press ``fn`` N at one point of the ``gentle`` part."""

    def __init__(self, probe: CellProbe, where: tuple[float, float] = (0.6, 0.05), fn: float = 15.0) -> None:
        from ..core.parts import FREEFORM_PARTS

        part = FREEFORM_PARTS["gentle"]
        self.probe = probe
        self.p_surface = part.point(*where)
        self.q = part.design_orientation(*where)
        self.normal = -quat.to_matrix(self.q)[:, 2]  # out of the part
        self.fn = fn

    def press(self, timeout: float = 30.0, descend_speed: float = 0.01, travel_speed: float = 0.02) -> bool:
        """Stream a move in the air from the current tool pose to above the point (at least
        10 mm up), a descent to the surface at ``descend_speed`` and the press; True once the
        force is within 1 N of ``fn`` for 0.3 s."""
        pr = self.probe
        if not pr.wait_until(lambda: bool(pr.truth), timeout):
            return False
        p0, _ = pr.tool()
        height = max(float((p0 - self.p_surface) @ self.normal), 0.01)
        hover = self.p_surface + height * self.normal
        t_travel = float(np.linalg.norm(hover - p0)) / travel_speed
        t_descend = height / descend_speed

        def sp(t: float) -> Setpoint:
            if t < t_travel:
                return p0 + (t / t_travel) * (hover - p0), self.q, 0.0
            a = min((t - t_travel) / t_descend, 1.0)
            return hover + a * (self.p_surface - hover), self.q, self.fn

        pr.stream(sp)
        good_since: list[float] = []

        def pressed() -> bool:
            ok = abs(pr.fn_recent(0.1) - self.fn) < 1.0
            if not ok:
                good_since.clear()
                return False
            if not good_since:
                good_since.append(time.monotonic())
            return time.monotonic() - good_since[0] > 0.3

        return pr.wait_until(pressed, timeout)

    def hold_stream(self, fn: float | None = None) -> None:
        """Keep streaming the pressing set-point (or ``fn``)."""
        force = self.fn if fn is None else fn
        self.probe.stream(lambda t: (self.p_surface, self.q, force))


def time_to_safe(probe: CellProbe, t0: float, z_tool: np.ndarray, p0: np.ndarray,
                 timeout: float = 2.0) -> float | None:
    """Spin ``timeout`` s, then the seconds from ``t0`` until the measured force is below 1 N
    (and stays there for 20 ms) and the tool has moved away (>= 0.3 mm along -z_tool from
    ``p0``); None if that did not happen."""
    probe.spin_for(timeout)
    fn = np.array([(t, f) for t, f in probe.fn if t >= t0])
    t_force = None
    if len(fn):
        low = fn[:, 1] < 1.0
        for i in np.flatnonzero(low):
            window = (fn[:, 0] >= fn[i, 0]) & (fn[:, 0] <= fn[i, 0] + 0.02)
            if low[window].all():
                t_force = float(fn[i, 0])
                break
    t_away = next((t for t, p, _ in probe.truth if t >= t0 and float((p0 - p) @ z_tool) >= 3e-4), None)
    if t_force is None or t_away is None:
        return None
    return max(t_force, t_away) - t0


def inject_while_holding(probe: CellProbe, good: Setpoint, bad: Sequence[tuple], seconds: float) -> int:
    """For ``seconds``, publish the ``good`` set-point every 8 ms and one of the ``bad``
    messages (publish() argument tuples) in between; returns how many bad ones were sent."""
    probe.stream(None)
    end = time.monotonic() + seconds
    k = 0
    nxt = time.monotonic()
    while time.monotonic() < end:
        probe.publish(*good)
        probe.publish(*bad[k % len(bad)])
        k += 1
        nxt += 0.008
        probe.spin_for(max(nxt - time.monotonic(), 0.0))
    return k


#: Watchdog parameters while the bench sets a scene up, and (the controller's defaults) while
#: it injects a fault.
SETUP_WATCHDOGS = {"setpoint_timeout": 0.3, "sensor_recovery": 2.0}
DEFAULT_WATCHDOGS = {"setpoint_timeout": 0.05, "sensor_recovery": 0.5}


def run_fault_bench(domain_id: int, log: Callable[[str], None] = print) -> tuple[list[FaultResult], dict]:
    """Start a bridge and a controller on ``domain_id``, inject each fault, return the rows
    and run information. Every node started here is stopped before returning."""
    from ..robot.kinematics import RobotModel

    bridge = bridge_process(domain_id).start()
    ctl = controller_process(domain_id).start()
    probe = CellProbe(domain_id, "fault_bench_probe")
    grinder = Grinder(probe)
    max_step = 1.5 * RobotModel("disc").qd_max * 0.008 + 1e-6
    rows: list[FaultResult] = []
    info: dict[str, Any] = {"domain_id": domain_id, "setup_retries": []}

    def ready(timeout: float = 60.0) -> bool:
        return probe.wait_until(lambda: bool(probe.truth) and bool(probe.cmds)
                                and probe.state().get("state") == "running", timeout)

    def watchdogs(values: dict[str, float]) -> None:
        res = probe.set_parameters(values)
        if not all(ok for ok, _ in res):
            raise RuntimeError(f"could not set the watchdog parameters {values}: {res}")

    def pressing(label: str, attempts: int = 3) -> bool:
        # A fresh pressing state. The probe and the bridge are Python processes on a possibly
        # loaded machine: the set-up runs with relaxed watchdogs (SETUP_WATCHDOGS) so that their
        # own stalls do not trip them; every injection runs with the defaults (DEFAULT_WATCHDOGS).
        watchdogs(SETUP_WATCHDOGS)
        for k in range(attempts):
            if probe.state().get("state") != "running" or k > 0:
                probe.stream(None)
                probe.spin_for(0.05)
                res = probe.reset_fault()
                if not res.success:  # e.g. a restarted driver not yet discovered: give it time
                    log(f"  {label}: reset_fault refused: {res.message}")
                    probe.spin_for(1.0)
                    continue
            if grinder.press() and probe.state().get("state") == "running":
                return True
            info["setup_retries"].append({"row": label, "state": probe.state()})
            log(f"  {label}: pressing set-up failed (fn {probe.fn_recent():.1f} N, {probe.state().get('reason')}); retry")
        return False

    def retract_row(name: str, inject: Callable[[], float], lost: str) -> None:
        if not pressing(name):
            rows.append(FaultResult(name, False, "could not set up the pressing state"))
            return
        p0, r0 = probe.tool()
        watchdogs(DEFAULT_WATCHDOGS)
        n_status = len(probe.status)
        t0 = inject()
        safe = time_to_safe(probe, t0, r0[:, 2], p0)
        st = next(((t, s) for t, s in probe.status[n_status:] if s["state"] == "fault"), None)
        detect = (st[0] - t0) if st else None
        lifted = float((p0 - probe.tool()[0]) @ r0[:, 2])
        survived = bridge.alive() and ctl.alive() and st is not None and safe is not None
        rows.append(FaultResult(name, survived, lost, None if detect is None else detect * 1e3,
                                None if safe is None else safe * 1e3,
                                {"fault": st[1]["reason"] if st else "", "lifted_mm": lifted * 1e3,
                                 "fn_after": probe.fn_fresh()}))
        log(f"  {name}: detected {_ms(detect)} ms, safe {_ms(safe)} ms, lifted {lifted * 1e3:.1f} mm")

    try:
        if not ready():
            raise RuntimeError("the cell did not come up:\n" + bridge.log_tail() + ctl.log_tail())

        # 1. The set-point stream stops while pressing (stepper killed or stalled).
        def stop_stream() -> float:
            probe.stream(None)
            return time.monotonic()
        retract_row("set-point stream stops (pressing 15 N)", stop_stream,
                    "the grind: retracted 10 mm, fault latched until ~/reset_fault")

        # 2-3. Bad desired poses, then absurd desired forces, while pressing: none may reach a
        # joint command, and the cell presses on with the good stream.
        def injection_row(name: str, label: str, good: Setpoint, bad: list, with_rejected: bool) -> None:
            n_cmd = len(probe.cmds)
            k = inject_while_holding(probe, good, bad, 1.0)
            probe.stream(lambda t: good)
            probe.spin_for(0.3)
            ok, why = command_stream_ok(probe.cmds[n_cmd:], max_step)
            f_after = probe.fn_fresh()
            survived = ok and probe.state().get("state") == "running" and abs(f_after - good[2]) < 2.0
            extra = {"rejected": probe.state().get("rejected")} if with_rejected else {}
            rows.append(FaultResult(name, survived, f"nothing: {k} rejected and counted", None, None,
                                    {"commands": why, "fn_after": f_after, **extra, "state": probe.state()}))
            log(f"  {label}: survived {survived}; {why}; fn {f_after:.1f} N")

        name = "bad desired poses (NaN, inf, |q| 1.1, frame, stale, 0.2 m jump, outside box)"
        if pressing(name):
            p, q, f = grinder.p_surface, grinder.q, grinder.fn
            bad = [(np.array([np.nan, 0.0, 0.0]), q, f), (p, np.array([np.inf, 0.0, 0.0, 0.0]), f),
                   (p, 1.1 * q, f), (p, q, f, "base_link"), (p, q, f, "world", "tool", time.time_ns() - 5_000_000_000),
                   (p + np.array([0.2, 0.0, 0.0]), q, f), (np.array([0.6, 0.05, -0.3]), q, f)]
            watchdogs(DEFAULT_WATCHDOGS)
            injection_row(name, "bad poses", (p, q, f), bad, with_rejected=True)
            name = "absurd desired forces (500, -10, NaN, inf, 60 N)"
            forces = [(p, q, v) for v in (500.0, -10.0, float("nan"), float("inf"), 60.0)]
            injection_row(name, "absurd forces", (p, q, f), forces, with_rejected=False)
        else:
            rows.append(FaultResult(name, False, "could not set up the pressing state"))

        # 4. Over-force: max_force lowered below the pressing force.
        probe.client(SetParameters, f"{CONTROLLER}/set_parameters")

        def lower_max_force() -> float:
            t0 = time.monotonic()
            res = probe.set_parameters({"max_force": 12.0})
            if not res[0][0]:
                log(f"  max_force refused: {res[0][1]}")
            return t0
        retract_row("over-force (max_force lowered to 12 N while pressing 15 N)", lower_max_force,
                    "the grind: retracted, fault latched until ~/reset_fault")
        probe.set_parameters({"max_force": 60.0})

        # 5. Excessive speed command: the desired pose runs away at 1 m/s along the surface.
        def run_away() -> float:
            p, q = grinder.p_surface.copy(), grinder.q
            direction = quat.to_matrix(q)[:, 0]
            probe.stream(lambda t: (p + min(t, 0.04) * 1.0 * direction, q, grinder.fn))
            return time.monotonic()
        retract_row("excessive speed command (1 m/s set-point stream)", run_away,
                    "the grind: retracted, fault latched until ~/reset_fault")

        # 6. joint_states and the wrench stop: the driver hangs (SIGSTOP for 1 s).
        name = "joint_states + wrench stop (driver hung 1 s)"
        if pressing(name):
            n_cmd, n_status = len(probe.cmds), len(probe.status)
            t0 = time.monotonic()
            watchdogs(DEFAULT_WATCHDOGS)
            bridge.signal(signal.SIGSTOP)
            probe.spin_for(1.0)
            last_seen = max((t for t, _ in probe.fn if t <= t0 + 1.0), default=t0)
            after = [c for c in probe.cmds[n_cmd:] if c[0] > last_seen]
            t_silent = max((c[0] for c in after), default=last_seen) - t0
            bridge.signal(signal.SIGCONT)
            probe.spin_for(1.0)
            states = [s["state"] for _, s in probe.status[n_status:]]
            survived = bridge.alive() and ctl.alive() and "sensor_lost" in states and "sensor_fault" in states
            st = next(((t, s) for t, s in probe.status[n_status:] if s["state"] == "sensor_lost"), None)
            back = pressing(name + " (after)")
            rows.append(FaultResult(name, survived and back,
                                    "the grind and 1 s of driver data; the arm held its last set-point; "
                                    "fault latched until ~/reset_fault",
                                    None if st is None else (st[0] - t0) * 1e3, t_silent * 1e3,
                                    {"commands_after_last_state": len(after), "states": states, "pressed_again": back}))
            log(f"  driver hung: states {states}, commands stopped after {t_silent * 1e3:.0f} ms, back {back}")
        else:
            rows.append(FaultResult(name, False, "could not set up the pressing state"))

        # 7. Controller SIGKILL while pressing, restart: the drive's command watchdog takes the
        # pressing force off (holds the measured joints) and the arm stays where it was.
        pressed = pressing("impedance_controller SIGKILL", attempts=5)
        watchdogs(DEFAULT_WATCHDOGS)
        p_pressed, _ = probe.tool()
        t_kill = time.monotonic()
        ctl.kill()
        unloaded = probe.wait_until(lambda: probe.fn_recent(0.05) < 1.0, 10.0)
        t_safe = time.monotonic() - t_kill if unloaded else None
        probe.spin_for(0.5)
        drift = float(np.linalg.norm(probe.tool()[0] - p_pressed))
        bridge_ok = bridge.alive() and probe.driver_alive_since(t_kill + 0.5)
        probe.stream(None)
        t_restart = time.monotonic()
        ctl.start()
        n_cmd = len(probe.cmds)
        up = probe.wait_until(lambda: len(probe.cmds) > n_cmd and probe.state().get("state") == "running", 60.0)
        t_up = time.monotonic() - t_restart
        p_now, _ = probe.tool()
        target = p_now + 0.02 * grinder.normal  # up off the part
        probe.stream(lambda t: (p_now + min(t / 1.0, 1.0) * (target - p_now), grinder.q, 0.0))
        probe.spin_for(2.5)
        moved = float(np.linalg.norm(probe.tool()[0] - p_now))
        probe.stream(None)
        rows.append(FaultResult("impedance_controller SIGKILL " + ("while pressing " if pressed else "") + "+ restart",
                                bridge_ok and unloaded and drift < 3e-3 and up and moved > 0.015,
                                f"the grind and the controller's state (faults, counters); the drive held the "
                                f"measured joints (force off, arm within {drift * 1e3:.2f} mm); commanding again "
                                f"{t_up:.1f} s after the restart",
                                None, None if t_safe is None else t_safe * 1e3,
                                {"drift_mm": drift * 1e3, "restart_s": t_up, "moved_mm": moved * 1e3,
                                 "pressing_at_kill": pressed}))
        log(f"  controller kill: force off after {_ms(t_safe)} ms (drift {drift * 1e3:.2f} mm), "
            f"back after {t_up:.1f} s, moved {moved * 1e3:.1f} mm")

        # 8. sim_bridge SIGKILL while pressing (if the set-up succeeds) + restart.
        pressed = pressing("sim_bridge SIGKILL", attempts=5)
        watchdogs(DEFAULT_WATCHDOGS)
        n_status = len(probe.status)
        t_kill = time.monotonic()
        bridge.kill()
        probe.spin_for(1.5)
        states = [s["state"] for _, s in probe.status[n_status:]]
        ctl_ok = ctl.alive() and "sensor_lost" in states and (not pressed or "sensor_fault" in states)
        st = next(((t, s) for t, s in probe.status[n_status:] if s["state"] == "sensor_lost"), None)
        t_restart = time.monotonic()
        bridge.start()
        came = probe.wait_until(lambda: probe.driver_alive_since(t_restart), 60.0)
        t_up = time.monotonic() - t_restart
        probe.spin_for(0.5)
        back = came and pressing("sim_bridge restart", attempts=5)
        rows.append(FaultResult("sim_bridge SIGKILL " + ("while pressing " if pressed else "") + "+ restart",
                                ctl_ok and came and back,
                                f"the simulation state (the arm restarts at its start pose); streams back "
                                f"{t_up:.1f} s after the restart, then ~/reset_fault",
                                None if st is None else (st[0] - t_kill) * 1e3, None,
                                {"states": states, "pressing_at_kill": pressed, "pressed_again": back}))
        log(f"  bridge kill: states {states}, back {back}")
    finally:
        probe.stream(None)
        info["real_time_factor"] = list(probe.rtf)
        info["controller_log"] = ctl.log_tail(6000)
        info["bridge_log"] = bridge.log_tail(2000)
        probe.close()
        ctl.close()
        bridge.close()
    return rows, info


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v * 1e3:.0f}"


def rows_as_dicts(rows: Sequence[FaultResult]) -> list[dict[str, Any]]:
    return [asdict(r) for r in rows]
