"""The shell orchestration as a user runs it: cell_up.sh, record_demos.sh, cell_down.sh.

One multi-process run on a free-form part (in lockstep): the cell comes up, one demonstrated pass is recorded
to a bag, the cell goes down; the bag reads with ``read_demo_bag``, the tool pressed during the
pass and stayed on the design surface, and none of the started processes is left running.
Also: Ctrl-C while the cell comes up brings it down, and bad arguments are refused. Each test
that starts nodes does so on its own ROS_DOMAIN_ID (``ros_domain``).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from geo_dmp_ros.core.parts import FREEFORM_PARTS  # noqa: E402
from geo_dmp_ros.io.bag_demo import read_demo_bag  # noqa: E402
from geo_dmp_ros.io.bag_reader import open_bag, read_topics  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
NODES = ("sim_bridge", "impedance_controller", "demo_recorder", "demonstrator", "grind_sequencer")


def _script(name: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SCRIPTS / name), *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def _running(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie has exited: it only waits to be reaped)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    state = next((line.split()[1] for line in status.splitlines() if line.startswith("State:")), "?")
    return state != "Z"


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _pids(run_dir: Path) -> dict[str, int]:
    """The PID files' PIDs (one being written, still empty, is left out)."""
    texts = {f.stem: f.read_text().strip() for f in (run_dir / "pids").glob("*.pid")}
    return {name: int(text) for name, text in texts.items() if text.isdigit()}


HOG = "import time\nend = time.time() + 300\nwhile time.time() < end:\n    pass\n"


def _realtime_threads(pid: int) -> int:
    """How many of the process's threads run at a real-time policy (SCHED_FIFO or SCHED_RR)."""
    n = 0
    for stat in Path(f"/proc/{pid}/task").glob("*/stat"):
        policy = int(stat.read_text().rsplit(")", 1)[1].split()[38])  # field 41 of proc(5)
        n += policy in (os.SCHED_FIFO, os.SCHED_RR)
    return n


def _logs(run_dir: Path) -> str:
    out = []
    for log in sorted((run_dir / "logs").glob("*.log")):
        out.append(f"--- {log.name}\n" + "\n".join(log.read_text(errors="replace").splitlines()[-15:]))
    return "\n".join(out)


def _trigger(service: str, domain: int) -> subprocess.CompletedProcess:
    """``service`` (std_srvs/Trigger) called on ``domain`` by ``tools.call_trigger``, as a user calls it."""
    return subprocess.run([sys.executable, "-m", "geo_dmp_ros.tools.call_trigger", service], capture_output=True,
                          text=True, timeout=60, env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))


@pytest.mark.cell
def test_one_demonstrated_pass_is_recorded_through_the_cell(tmp_path: Path, ros_domain: int) -> None:
    run = tmp_path / "run"
    part = FREEFORM_PARTS["gentle"]
    # A shorter line (margin 6 cm, 170 mm): about 8 s of grinding. The desired force is
    # recorded too, to tell the pass from the approach, the touch and the lift. In lockstep:
    # in real time this VM's CPU, 45 % of it taken by the hypervisor under load, froze the
    # demonstrator or the bridge for 60-150 ms and the pressing controller retracted (CI,
    # 2026-12-16; 1 run in 4 beside a CPU hog).
    # (With one more node and its parameters, as the main job starts its stepper.)
    up = _script("cell_up.sh", str(run), "--part", "gentle", "--domain", str(ros_domain),
                 "--demo-param", "margin:=0.06", "--record-topics", "ft_sensor/wrench,tool_pose,grind/desired_wrench",
                 "--lockstep", "--with", "dmp_stepper", "--with-param", "dmp_stepper:method:=quat",
                 "--with-param", "dmp_stepper:rate_hz:=500.0")
    pids = _pids(run)
    try:
        assert up.returncode == 0, up.stderr + _logs(run)
        assert set(pids) == set(NODES) | {"dmp_stepper"}
        end = time.monotonic() + 20.0
        while "dmp_stepper: method" not in (run / "logs" / "dmp_stepper.log").read_text() and time.monotonic() < end:
            time.sleep(0.1)
        assert "dmp_stepper: method quat, 500 Hz" in (run / "logs" / "dmp_stepper.log").read_text()
        assert (run / "env.sh").read_text().count(f"ROS_DOMAIN_ID={ros_domain}\n") == 1
        assert "GEO_DMP_LOCKSTEP=1" in (run / "env.sh").read_text()
        assert all(_running(pid) for pid in pids.values())

        rec = _script("record_demos.sh", str(run), "--passes", "1", "--timeout", "60")
        assert rec.returncode == 0, rec.stderr + _logs(run)
        bags = rec.stdout.split()
        assert len(bags) == 1 and Path(bags[0]).parent == run / "bags"
        assert "line" in rec.stderr and "whole pass" in rec.stderr  # the pass durations
        status = _trigger("/demonstrator/status", ros_domain)
        assert status.returncode == 0, status.stderr
        state = json.loads(status.stdout)
        assert state["state"] == "idle" and state["demonstrations"] == 1
        assert "line 2/5" in state["next"] and "line 1/5" in state["last"]
        # A rejected recording's retry (record_demos) plays the same line again.
        again = _trigger("/demonstrator/repeat", ros_domain)
        assert again.returncode == 0 and "line 1/5" in again.stdout and "again" in again.stdout, again
        # Every recording rejected (tool_pose comes every 8 ms, a gap over 5 ms is a loss): the
        # retry plays the same line, so after two tries the walk has done line 1 once, not 1 and 2.
        rejected = _script("record_demos.sh", str(run), "--passes", "1", "--retries", "1", "--max-gap", "0.005",
                           "--timeout", "60")
        assert rejected.returncode == 1 and rejected.stderr.count("lost tool_pose messages") == 2, rejected.stderr
        state = json.loads(_trigger("/demonstrator/status", ros_domain).stdout)
        assert state["demonstrations"] == 1 and "line 1/5" in state["last"] and "line 2/5" in state["next"], state
    finally:
        down = _script("cell_down.sh", str(run))
    assert down.returncode == 0, down.stderr
    assert not [name for name, pid in pids.items() if _running(pid)], "processes left running"
    assert not list((run / "pids").glob("*.pid"))

    demo = read_demo_bag(bags[0])
    # The pass: where the demonstrator asked for more than 5 N (the touch asks 2.5 N).
    info = open_bag(bags[0])
    data = read_topics(info, ["/tool_pose", "/ft_sensor/wrench", "/grind/desired_wrench"])
    t_pose = np.sort([_stamp(m) for _, m in data["/tool_pose"]])
    t_wrench = min(_stamp(m) for _, m in data["/ft_sensor/wrench"])
    t_pose = t_pose[t_pose >= t_wrench - 0.05]  # as read_demo_bag keeps them: t = 0 at t_pose[0]
    t_des = np.array([_stamp(m) for _, m in data["/grind/desired_wrench"]])
    fn_des = np.array([m.wrench.force.z for _, m in data["/grind/desired_wrench"]])
    asked = np.interp(demo.t + t_pose[0], t_des, fn_des) > 5.0
    assert demo.t[asked][-1] - demo.t[asked][0] > 4.0, "hardly any pass"
    assert np.mean(demo.fn[asked] > 5.0) > 0.8, "the tool did not press during the pass"
    assert demo.fn[asked].mean() == pytest.approx(fn_des[fn_des > 5.0].mean(), rel=0.15)
    pressing = demo.fn > 5.0
    x, y, z = demo.p[pressing].T
    assert np.max(np.abs(z - part.height(x, y))) < 1e-3, "the tool left the design surface"
    assert np.ptp(x) > 0.1  # it went along the line (along x)
    assert np.all(part.contains(x, y))
    assert demo.fn[0] < 1.0 and demo.fn[-1] < 1.0  # starts and ends in the air


def _interrupt_while_coming_up(run: Path, domain: int) -> tuple[int, str, dict[str, int]]:
    """Start cell_up, stop its bridge as soon as it starts, Ctrl-C once every node has a PID:
    (cell_up's exit code, its stderr, the nodes' PIDs). No cell outlives the call."""
    # Its own session, so the "terminal" Ctrl-C can go to its whole foreground group. The nodes
    # at niceness 19, and the bridge held stopped from its start until the Ctrl-C, so the cell
    # is normally still coming up when it comes (at niceness -10 five importing nodes starved
    # this process for seconds and the cell was up first).
    # Normal scheduling for cell_up and its nodes whatever this process runs at: nodes that
    # inherited SCHED_FIFO ignored their niceness and starved this poll.
    proc = subprocess.Popen(["bash", str(SCRIPTS / "cell_up.sh"), str(run), "--domain", str(domain),
                             "--nice", "19"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            start_new_session=True,
                            preexec_fn=lambda: os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0)))
    bridge = None
    err = ""
    try:
        deadline = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < deadline:
            pids = _pids(run)
            if bridge is None and "sim_bridge" in pids:
                bridge = pids["sim_bridge"]
                os.kill(bridge, signal.SIGSTOP)
            if len(pids) == len(NODES):
                break
            time.sleep(0.001)  # a warm bridge is up ~0.7 s after it starts
        pids = _pids(run)
        assert set(pids) == set(NODES), proc.stderr.read() if proc.poll() is not None else "no PID files"
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            os.kill(bridge, signal.SIGCONT)  # it takes cell_down's SIGINT like the others
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        if bridge is not None:
            try:
                os.kill(bridge, signal.SIGCONT)  # a stopped bridge cannot take cell_down's SIGINT
            except ProcessLookupError:
                pass
        if _pids(run):  # whatever happened, no cell outlives the test (one that came up slowed the rest)
            _script("cell_down.sh", str(run))
    return proc.returncode, err, pids


@pytest.mark.cell
def test_ctrl_c_while_coming_up_brings_the_cell_down(tmp_path: Path, ros_domain: int) -> None:
    # In the suite the cell has come up (cell_up exited 0) before the Ctrl-C got to it, the
    # bridge stopped too late (in four runs of one session, never alone: a warm bridge is up
    # ~0.7 s after it starts, and pytest's poll was slower than that there). Such a try proves
    # nothing either way and is made again; if every try raced, the test says so and skips.
    tries = []
    for k in range(3):
        code, err, pids = _interrupt_while_coming_up(tmp_path / f"run{k}", ros_domain)
        tries.append(code)
        if code != 0 or "cell up in" not in err:
            break
    else:
        pytest.skip(f"the cell came up before the Ctrl-C in all {len(tries)} tries: the interrupt was not exercised")
    assert code == 130, (tries, err)
    assert "interrupted" in err
    deadline = time.monotonic() + 5.0
    while any(_running(pid) for pid in pids.values()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [name for name, pid in pids.items() if _running(pid)], "processes left running"


@pytest.mark.cell
def test_the_demonstrator_refuses_bad_parameters_at_start_up(ros_domain: int) -> None:
    exe = Path(sys.executable).parent / "demonstrator"
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    for args, says in ((["-p", "part:=teapot"], "unknown part"), (["-p", "speed:=0.0"], "speed"),
                       (["-p", "part:=chamfer", "-p", "pattern:=raster"], "free-form part")):
        out = subprocess.run([str(exe), "--ros-args", *args], capture_output=True, text=True, timeout=60, env=env)
        assert out.returncode != 0
        assert "bad parameters" in out.stderr and says in out.stderr, out.stderr


@pytest.mark.cell
def test_the_demonstrator_validates_parameter_changes_and_needs_feedback(ros_domain: int) -> None:
    import rclpy
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    from geo_dmp_ros.nodes.demonstrator import Demonstrator

    # Nothing publishes here: a short first wait for the feedback that never comes.
    rclpy.init(args=["--ros-args", "-p", "first_feedback_timeout:=1.0"], domain_id=ros_domain)
    node = None
    try:
        node = Demonstrator()
        refused = {
            "speed": 0.0, "pass_index": 5, "direction": "z", "part": "teapot", "rate": 50.0,
        }
        for name, value in refused.items():
            (res,) = node.set_parameters([Parameter(name, value=value)])
            assert not res.successful and res.reason, name
        res = node.set_parameters_atomically([Parameter("n_passes", value=3), Parameter("pass_index", value=2)])
        assert res.successful, res.reason
        status = json.loads(node._on_status(Trigger.Request(), Trigger.Response()).message)
        assert status["state"] == "idle" and "line 3/3" in status["next"]
        # Nothing publishes tool_pose on this domain: the demonstration is refused, with why.
        resp = node._on_demonstrate(Trigger.Request(), Trigger.Response())
        assert not resp.success and "no tool_pose" in resp.message
        resp = node._on_repeat(Trigger.Request(), Trigger.Response())
        assert not resp.success and "nothing to repeat" in resp.message
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.parametrize(
    "script, args, code, says",
    [
        ("cell_up.sh", [], 2, "Usage"),
        ("cell_up.sh", ["RUN", "--part", "teapot"], 2, "unknown part"),
        ("cell_up.sh", ["RUN", "--tool", "hammer"], 2, "unknown tool"),
        ("cell_up.sh", ["RUN", "--domain", "300"], 2, "0-101"),
        ("cell_up.sh", ["RUN", "--part"], 2, "needs a value"),
        ("cell_up.sh", ["RUN", "--colour", "red"], 2, "unknown option"),
        ("cell_down.sh", [], 2, "Usage"),
        ("cell_down.sh", ["RUN"], 0, "nothing running"),
        ("record_demos.sh", ["RUN"], 1, "no cell"),
        ("record_demos.sh", ["RUN", "--passes", "0"], 2, "positive integer"),
        ("record_demos.sh", ["RUN", "--retries", "-1"], 2, "non-negative"),
        ("cell_up.sh", ["RUN", "--nice", "low"], 2, "integer"),
        ("cell_up.sh", ["RUN", "--low-priority"], 2, "needs --lockstep"),
        ("cell_up.sh", ["RUN", "--with-param", "dmp_stepper"], 2, "NODE:NAME:=VALUE"),
        ("cell_up.sh", ["RUN", "--with-param", "dmp_stepper:method:=quat"], 2, "which no --with starts"),
    ],
)
def test_scripts_refuse_bad_arguments(tmp_path: Path, script: str, args: list[str], code: int, says: str) -> None:
    out = _script(script, *[str(tmp_path / "run") if a == "RUN" else a for a in args], timeout=30)
    assert out.returncode == code, out.stderr
    assert says in out.stderr
    assert not (tmp_path / "run" / "pids").exists() or not list((tmp_path / "run" / "pids").glob("*.pid"))


@pytest.mark.cell
def test_two_lockstep_demonstrations_are_the_same(tmp_path: Path, ros_domain: int) -> None:
    """The same pass demonstrated in two lockstep cells, one at low priority beside a busy loop,
    is the same trajectory in simulated time from the first contact on: the player counts from
    the pass's first cycle (differences of seconds since the bridge's start-up rounded its
    segment ends a cycle either way), and each cycle takes the force stamped at it, not the
    newest reading (the simulation steps on while it answers)."""
    demos = []
    for k, low in enumerate(([], ["--low-priority"])):
        run = tmp_path / f"run{k}"
        # The second at low priority (niceness 19, no real-time loops) beside a busy loop on one
        # of the two cores, as the main job records the chamfer beside the free-form cell.
        hog = subprocess.Popen([sys.executable, "-c", HOG]) if low else None
        try:
            if hog is not None:
                os.sched_setaffinity(hog.pid, {0})
            up = _script("cell_up.sh", str(run), "--part", "gentle", "--domain", str(ros_domain),
                         "--demo-param", "margin:=0.08", "--record-topics", "ft_sensor/wrench,tool_pose", "--lockstep",
                         *low, timeout=240.0)
            assert up.returncode == 0, up.stderr + _logs(run)
            rec = _script("record_demos.sh", str(run), "--passes", "1", "--timeout", "120", timeout=300.0)
            assert rec.returncode == 0, rec.stderr + _logs(run)
            demos.append(read_demo_bag(Path(rec.stdout.split()[0])))
            if low:
                pids = _pids(run)
                assert {name: os.getpriority(os.PRIO_PROCESS, pid) for name, pid in pids.items()} == dict.fromkeys(pids, 19)
                assert not {name: n for name, pid in pids.items() if (n := _realtime_threads(pid))}, "real-time threads"
        finally:
            if hog is not None:
                hog.kill()
                hog.wait(timeout=10)
            assert _script("cell_down.sh", str(run)).returncode == 0
    # Simulated time from the first contact (the recordings start and stop at wall-clock times).
    rel = [np.round(d.t - d.t[np.flatnonzero(d.fn > 2.0)[0]], 4) for d in demos]
    common, ia, ib = np.intersect1d(rel[0], rel[1], return_indices=True)
    contact = [int((d.fn > 2.0).sum()) for d in demos]
    assert contact[0] == contact[1] and len(common) >= contact[0], (contact, len(common))
    # From the first contact on. Before it, the arm is still settling from ~/prepare's move for
    # as long as the service calls between took (wall time, in which the lockstep cell runs on),
    # so the approach starts a little differently: in the suite a pair was 98 um apart at the
    # recording's first sample, 6 um 1 s before contact and 0.2 um at contact.
    pressing = common >= 0.0
    gap = np.abs(demos[0].p[ia[pressing]] - demos[1].p[ib[pressing]]).max()
    force_gap = np.abs(demos[0].fn[ia[pressing]] - demos[1].fn[ib[pressing]]).max()
    print(f"lockstep demonstrations: {int(pressing.sum())} common samples from contact, gap {gap * 1e6:.3f} um, "
          f"{force_gap:.5f} N")
    assert gap < 5e-6, f"the two demonstrations differ by {gap * 1e6:.3f} um"
    assert force_gap < 0.01, f"the two demonstrations' forces differ by {force_gap:.4f} N"
