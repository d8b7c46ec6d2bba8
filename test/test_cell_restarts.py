"""Killing any one node with SIGKILL during a grind leaves the others running and safe, and
starting it again brings the cell back (the controller's and the driver's own kills are in
test_cell_faults.py).

One cell (scripts/cell_up.sh --lockstep plus the encoder, the generator and the stepper, each
its own process), three grinds across the curved part, one kill in each. Lockstep, so that only
the kills end a grind: in real time this VM's stalls (the hypervisor takes 45 % of the CPU under
load, 60-150 ms at a time) tripped the controller's 50 ms set-point watchdog in the first grind
beside a CPU hog.

- the generator and the encoder: the running grind does not need them and ends normally; started
  again, they encode and plan again;
- the stepper: the controller waits 3 s of wall time for the pressing stream's next set-point,
  then its set-point watchdog retracts (force off); the grind client says the stepper went
  silent; started again (and the fault cleared), the next grind runs;
- the recorder while it records the grind: the grind ends normally, the killed bag recovers.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.io.bag_reader import open_bag
from geo_dmp_ros.bench.cell_probe import CellProbe

pytestmark = pytest.mark.cell

ROOT = Path(__file__).resolve().parents[1]
BAGS = ROOT / "bags" / "curved_raster"
TOPICS = "ft_sensor/wrench,tool_pose,grind/desired_pose,grind/desired_wrench,joint_commands"
NODES = ("sim_bridge", "impedance_controller", "demo_recorder", "surface_encoder", "trajectory_generator",
         "dmp_stepper")
SERVICES = {"surface_encoder": "/surface_encoder/encode", "trajectory_generator": "/trajectory_generator/plan_grind",
            "dmp_stepper": "/dmp_stepper/start"}


def _env(domain: int) -> dict[str, str]:
    return dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}", ROS_DOMAIN_ID=str(domain))


def sh(domain: int, *args, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=_env(domain))


def _pid(run: Path, node: str) -> int:
    return int((run / "pids" / f"{node}.pid").read_text())


def _alive(run: Path, node: str) -> bool:
    try:
        os.kill(_pid(run, node), 0)
    except (OSError, ValueError):
        return False
    return True


def _kill(run: Path, node: str) -> None:
    pid = _pid(run, node)
    os.kill(pid, signal.SIGKILL)
    end = time.monotonic() + 10.0
    while _alive(run, node) and time.monotonic() < end:
        time.sleep(0.05)
    assert not _alive(run, node), f"{node} survived SIGKILL"
    (run / "pids" / f"{node}.pid").unlink()


def _start(domain: int, run: Path, node: str, *params: str) -> None:
    args = [ROOT / "scripts/start_node.sh", run, node]
    for p in params:
        args += ["-p", p]
    r = sh(domain, *args)
    assert r.returncode == 0, r.stderr
    w = sh(domain, sys.executable, "-m", "geo_dmp_ros.tools.wait_for", "--quiet", "--timeout", "90", "--services",
           SERVICES[node], timeout=120)
    assert w.returncode == 0, w.stderr + (run / "logs" / f"{node}.log").read_text()[-2000:]


def _encode(domain: int) -> None:
    enc = sh(domain, sys.executable, "-m", "geo_dmp_ros.tools.call_trigger", "/surface_encoder/encode",
             "--timeout", "300", timeout=320)
    assert enc.returncode == 0, enc.stderr


def _start_encoder(domain: int, run: Path) -> None:
    _start(domain, run, "surface_encoder", f"demo_dir:={BAGS}", f"model_path:={run}/model.npz")


def _grind(domain: int, start, goal, *, record_in: Path | None = None) -> subprocess.Popen:
    """A grind in the background: ``geo-dmp grind``, or scripts/grind.sh recording it."""
    if record_in is not None:
        cmd = [ROOT / "scripts/grind.sh", record_in, *start, *goal]
    else:
        cmd = ["geo-dmp", "grind", "--start", *start, "--goal", *goal]
    return subprocess.Popen([str(c) for c in cmd], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(domain))


def _wait_pressing(probe: CellProbe, grind: subprocess.Popen) -> None:
    """Until the tool presses (> 5 N) on a running pass."""
    ok = probe.wait_until(lambda: grind.poll() is not None or probe.fn_recent(0.05) > 5.0, 120.0)
    assert ok and grind.poll() is None, f"the grind never pressed: {grind.poll()} {grind.stderr.read() if grind.poll() is not None else ''}"
    probe.spin_for(0.5)


def _others_alive(run: Path, killed: tuple[str, ...]) -> None:
    dead = [n for n in NODES if n not in killed and not _alive(run, n)]
    assert not dead, f"{dead} died with {killed}"


@pytest.mark.skipif(not BAGS.is_dir(), reason="bags/curved_raster not shipped")
def test_sigkill_of_any_node_during_a_grind_leaves_the_cell_safe_and_restartable(tmp_path, ros_domain):
    run = tmp_path / "cell"
    up = sh(ros_domain, ROOT / "scripts/cell_up.sh", run, "--part", "curved", "--tool", "disc", "--domain", ros_domain,
            "--record-topics", TOPICS, "--lockstep", timeout=240)
    probe = None
    try:
        assert up.returncode == 0, up.stderr
        _start_encoder(ros_domain, run)
        _start(ros_domain, run, "trajectory_generator")
        _start(ros_domain, run, "dmp_stepper", "tool_frame:=tool_disc_tcp")
        _encode(ros_domain)
        probe = CellProbe(ros_domain, "restart_probe")
        part = get_freeform_part("curved")
        a, b = part.point(0.63, -0.05), part.point(0.63, 0.05)

        # 1. The generator and the encoder, mid-grind: the pass does not need them.
        g = _grind(ros_domain, a, b)
        _wait_pressing(probe, g)
        n_status = len(probe.status)
        _kill(run, "trajectory_generator")
        _kill(run, "surface_encoder")
        out, err = g.communicate(timeout=180)
        assert g.returncode == 0, err
        states = {s["state"] for _, s in probe.status[n_status:]}
        assert "fault" not in states, probe.status[n_status:]
        _others_alive(run, ("trajectory_generator", "surface_encoder"))
        _start_encoder(ros_domain, run)
        _start(ros_domain, run, "trajectory_generator")
        _encode(ros_domain)

        # 2. The stepper, mid-grind: the controller's set-point watchdog retracts the tool.
        g = _grind(ros_domain, b, a)
        _wait_pressing(probe, g)
        n_status = len(probe.status)
        _kill(run, "dmp_stepper")
        # Usually the set-point watchdog retracts ("fault"). A SIGKILLed Fast DDS participant can
        # also stall the others' shared-memory traffic for over sensor_recovery (0.5 s): then the
        # controller latches "sensor_fault" and stops commanding, and the drive's command watchdog
        # takes the pre-load off. Either way the tool must stop pressing (seen once in CI).
        assert probe.wait_until(lambda: probe.state().get("state") in ("fault", "sensor_fault"), 10.0), probe.state()
        st = probe.state()
        assert ("set-point stream lost" in st["reason"] if st["state"] == "fault"
                else "while pressing" in st["reason"]), st
        assert probe.wait_until(lambda: probe.fn_recent(0.05) < 1.0, 10.0), probe.fn_recent(0.05)
        out, err = g.communicate(timeout=60)
        assert g.returncode != 0 and "the stepper went silent" in err, (out, err)
        _others_alive(run, ("dmp_stepper",))
        _start(ros_domain, run, "dmp_stepper", "tool_frame:=tool_disc_tcp")
        assert probe.reset_fault().success

        # 3. The recorder, while it records the grind: the pass ends; the killed bag recovers.
        g = _grind(ros_domain, a, b, record_in=run)
        _wait_pressing(probe, g)
        _kill(run, "demo_recorder")
        out, err = g.communicate(timeout=180)
        # As in 2, the SIGKILLed participant can stall the others' shared-memory traffic long
        # enough that the lift-off's set-points stop and the controller retracts (seen once in
        # the suite): the grind then fails, safely, and says why; the bag recovers either way.
        if g.returncode != 0:
            assert "the controller went into a fault" in err, (out, err)
            assert probe.wait_until(lambda: probe.fn_recent(0.05) < 1.0, 10.0), probe.fn_recent(0.05)
        _others_alive(run, ("demo_recorder",))
        bag = Path(err.split("recording to ", 1)[1].split()[0])
        rec = sh(ros_domain, "geo-dmp", "bag", "recover", bag, timeout=120)
        assert rec.returncode == 0, rec.stderr
        recovered = open_bag(bag.parent / f"{bag.name}_recovered")
        assert {"ft_sensor/wrench", "grind/desired_pose"} <= {t.strip("/") for t in recovered.topics}, recovered.topics
        assert recovered.message_count > 1000  # seconds of 1 kHz streams up to the kill
    finally:
        if probe is not None:
            probe.close()
        down = sh(ros_domain, ROOT / "scripts/cell_down.sh", run, timeout=60)
        print(down.stdout, down.stderr)
    assert down.returncode == 0, down.stderr
    assert not list((run / "pids").glob("*.pid"))
