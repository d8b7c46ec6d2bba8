"""Coverage of the demonstrated area: the core tiling (geo_dmp_ros.core.coverage), the
trajectory generator's ``~/plan_coverage`` (a separate process), ``geo-dmp coverage`` and
``geo-dmp grind --coverage`` and ``--jobs`` in the lockstep cell, each on a ROS_DOMAIN_ID from the
fixtures."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.cli.main import main
from geo_dmp_ros.core.coverage import TOOL_FOOTPRINT_WIDTH, plan_coverage
from geo_dmp_ros.core.parts import get_freeform_part
from geo_dmp_ros.core.surface_model import Support, encode
from geo_dmp_ros.core.craftsman import SURFACE_EXPERIMENT_STYLE, raster_demonstrations
from geo_dmp_ros.io.csv_io import read_demo_csv
from geo_dmp_ros.io.surface_model_file import save_surface_model
from surface_helpers import outer_thirds

ROOT = Path(__file__).resolve().parents[1]
PART = get_freeform_part("gentle")  # 14 demonstrated lines 20 mm apart along x, 0.29 m x 0.26 m
FOOT = TOOL_FOOTPRINT_WIDTH["disc"]


@pytest.fixture(scope="module")
def demos():
    return raster_demonstrations(PART, np.random.default_rng(0), SURFACE_EXPERIMENT_STYLE.replace(repeats=1, rate=50.0))


@pytest.fixture(scope="module")
def model(demos):
    return encode(demos)


def _local(x: float, y: float) -> np.ndarray:
    return PART.point(PART.center[0] + x, PART.center[1] + y)


def _across(model, passes) -> tuple[np.ndarray, np.ndarray]:
    """Across-coordinates (y, m) of the support points and of each pass's median, rel. to the centre."""
    sup = model.frame.to_world(model.support.uv, model.surface(model.support.uv))[:, 1] - PART.center[1]
    return sup, np.array([np.median(p.plan.p[:, 1]) for p in passes]) - PART.center[1]


# ------------------------------------------------------------------------------------------ core

@pytest.mark.parametrize("step_over", [0.5 * FOOT, FOOT])
def test_passes_tile_the_support_at_the_step_over(model, step_over) -> None:
    cov = plan_coverage(model, step_over, start=_local(-0.1, 0.0), goal=_local(0.1, 0.0))
    sup_y, rows = _across(model, cov.passes)
    # One pass per step-over across the support's points (the support adds its rim; lines too
    # short inside it are dropped): the count follows from width / step-over.
    expected = (sup_y.max() - sup_y.min()) / step_over + 1
    assert abs(len(cov.passes) - expected) <= 1.0, (len(cov.passes), expected)
    assert np.all(np.diff(np.sort(rows)) == pytest.approx(step_over, abs=2e-3))
    assert np.sign(cov.passes[0].goal[0] - cov.passes[0].start[0]) == 1  # the first runs start -> goal
    directions = np.sign([p.goal[0] - p.start[0] for p in cov.passes])
    assert np.all(directions[1:] == -directions[:-1])  # boustrophedon
    for p in cov.passes:
        uv, off = model.project(p.plan.p)
        assert np.all(model.support.contains(uv)) and np.abs(off).max() < 1e-6
        np.testing.assert_allclose(p.plan.p[[0, -1]], [p.start, p.goal], atol=1e-9)
    assert cov.fraction > (0.98 if step_over < FOOT else 0.95), cov.fraction
    assert cov.area == pytest.approx(model.info["support_area_m2"], rel=0.05)
    s = cov.summary()
    assert s["passes"] == len(cov.passes) and len(s["pass_list"]) == len(cov.passes)
    assert s["total_length_m"] == pytest.approx(sum(p.plan.path_length() for p in cov.passes))


def test_default_direction_is_the_narrow_one(model) -> None:
    # The demonstrated region is 0.29 m along x and 0.26 m across: the passes run along x.
    cov = plan_coverage(model, 0.5 * FOOT)
    assert abs(cov.direction[0]) > 0.999
    assert cov.fraction > 0.98
    assert cov.summary()["passes"] == len(cov.passes) >= 17


def test_a_rectangle_gets_its_lines_and_reports_what_is_left(model) -> None:
    a, b = _local(-0.05, -0.03), _local(0.05, -0.03)
    cov = plan_coverage(model, 0.02, footprint_width=0.02, start=a, goal=b, width=0.055)
    # Lines k = 0, 1, 2 at 0, 20, 40 mm, each from start's x to goal's x, alternating.
    assert [p.line for p in cov.passes] == [0, 1, 2]
    _, rows = _across(model, cov.passes)
    np.testing.assert_allclose(rows, [-0.03, -0.01, 0.01], atol=1e-3)
    assert all(p.length == pytest.approx(0.1, abs=2e-3) and not p.trimmed for p in cov.passes)
    # Half a footprint (10 mm) past the last line reaches 50 mm of the 55 mm asked for.
    assert cov.fraction == pytest.approx(50 / 55, abs=0.02)
    right = plan_coverage(model, 0.02, footprint_width=0.02, start=a, goal=b, width=-0.04)
    np.testing.assert_allclose(_across(model, right.passes)[1], [-0.03, -0.05, -0.07], atol=1e-3)


def test_lines_beyond_the_support_are_refused_and_reported(model) -> None:
    cov = plan_coverage(model, 0.5 * FOOT, start=_local(-0.05, 0.1), goal=_local(0.05, 0.1), width=0.075)
    kept = [p.line for p in cov.passes]
    refused = [k for k, _ in cov.refused]
    assert sorted(kept + refused) == list(range(6))  # every line asked for is accounted for
    assert kept[:2] == [0, 1] and refused and max(refused) == 5
    assert all("demonstrated region" in why for _, why in cov.refused)
    assert cov.summary()["refused"][0]["reason"]


def test_passes_across_a_gap_are_trimmed(demos) -> None:
    # Only the two outer thirds of every pass demonstrated: each line leaves the support and comes back.
    gap_model = encode(outer_thirds(demos, PART.center[0]))
    cov = plan_coverage(gap_model, 0.5 * FOOT, start=_local(-0.12, 0.0), goal=_local(-0.08, 0.0))
    assert len(cov.trimmed) >= 15 and len(cov.trimmed) >= len(cov.passes) - 2
    assert all("comes back" in cov.passes[i].note for i in cov.trimmed)
    for p in cov.passes:
        assert np.all(gap_model.support.contains(gap_model.project(p.plan.p)[0]))
        assert p.plan.path_length() < 0.11  # one patch only, never across the gap


def test_bad_requests_are_refused_with_the_numbers(model) -> None:
    with pytest.raises(ValueError, match=r"step-over 40.00 mm is larger than the tool footprint 30.00 mm \(disc\)"):
        plan_coverage(model, 0.04)
    with pytest.raises(ValueError, match=r"step-over 3.00 mm is larger than the tool footprint 2.00 mm \(pen\)"):
        plan_coverage(model, 0.003, tool="pen")
    with pytest.raises(ValueError, match="step-over must be positive"):
        plan_coverage(model, 0.0)
    with pytest.raises(ValueError, match="unknown tool 'brush'"):
        plan_coverage(model, 0.01, tool="brush")
    with pytest.raises(ValueError, match="both start and goal"):
        plan_coverage(model, 0.01, start=_local(0.0, 0.0))
    with pytest.raises(ValueError, match="start at .* outside the demonstrated region"):
        plan_coverage(model, 0.01, start=_local(0.0, 0.3), goal=_local(0.0, 0.0))


def test_empty_and_too_small_supports_are_refused(model) -> None:
    # A support of one point, 0.1 mm around it: no area to cover at all.
    empty = dataclasses.replace(model, support=Support(model.support.uv[:1], 1e-4))
    with pytest.raises(ValueError, match="the demonstrated support is empty in the model: nothing to cover"):
        plan_coverage(empty, 0.01)
    # 3 mm around it: some area, but no pass of 20 mm fits.
    tiny = dataclasses.replace(model, support=Support(model.support.uv[:1], 0.003))
    with pytest.raises(ValueError, match="no coverage pass fits inside the demonstrated support"):
        plan_coverage(tiny, 0.01)


# ------------------------------------------------------------------------------------------- CLI

@pytest.fixture(scope="module")
def model_file(model, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("coverage") / "gentle.gsm"
    save_surface_model(path, model)
    return path


def test_cli_writes_passes_summary_and_picture(model_file, tmp_path, capsys) -> None:
    out = tmp_path / "cov"
    out.mkdir()
    (out / "pass_999.csv").write_text("stale")  # from an earlier, larger coverage
    rc = main(["coverage", "--model", str(model_file), "--step-over", "0.015", "--out", str(out),
               "--start", *map(str, _local(-0.1, 0.0)), "--goal", *map(str, _local(0.1, 0.0))])
    text = capsys.readouterr().out
    assert rc == 0
    summary = json.loads((out / "coverage.json").read_text())
    files = sorted(out.glob("pass_*.csv"))
    assert len(files) == summary["passes"] >= 17
    assert summary["coverage_fraction"] > 0.98 and summary["step_over_m"] == 0.015
    assert summary["footprint_width_m"] == FOOT and isinstance(summary["trimmed"], list)
    for f, row in zip(files, summary["pass_list"]):
        ref = read_demo_csv(f)
        assert ref.path_length() == pytest.approx(row["length_m"], rel=1e-6)
        np.testing.assert_allclose(ref.p[0], row["start"], atol=1e-6)
    assert (out / "coverage.png").stat().st_size > 10_000
    assert f"{summary['passes']} passes" in text and "% of" in text


def test_constant_force_baseline_plans_the_same_path(model, model_file, tmp_path, capsys) -> None:
    """force mode 'mean' (the baseline): the same passes, pressing the field's mean all along."""
    from geo_dmp_ros.core.surface_planner import constant_force_of, plan_pass

    a, b = _local(-0.08, -0.05), _local(0.08, 0.05)
    field, flat = plan_pass(model, a, b), plan_pass(model, a, b, constant_force=14.0)
    np.testing.assert_array_equal(field.p, flat.p)
    assert np.ptp(field.fn) > 2.0 and np.all(flat.fn == 14.0)
    mean = model.mean_force()
    # The gentle part's design force is 12-20 N over its halves.
    assert 12.0 < mean < 20.0 and constant_force_of(model, "mean") == mean
    assert constant_force_of(model, "field") is None and constant_force_of(model, "9.5") == 9.5
    for bad in ("-3", "0", "strong"):
        with pytest.raises(ValueError, match="force mode"):
            constant_force_of(model, bad)
    for mode, out in (("field", tmp_path / "field"), ("mean", tmp_path / "mean")):
        assert main(["coverage", "--model", str(model_file), "--step-over", "0.03", "--out", str(out),
                     "--force", mode, "--no-plot"]) == 0
    capsys.readouterr()
    f_field, f_mean = (read_demo_csv(tmp_path / m / "pass_000.csv") for m in ("field", "mean"))
    np.testing.assert_allclose(f_field.p, f_mean.p)
    assert np.allclose(f_mean.fn, mean, atol=1e-6) and np.ptp(f_field.fn) > 1.0
    assert json.loads((tmp_path / "mean" / "coverage.json").read_text())["force"] == "mean"
    assert main(["coverage", "--model", str(model_file), "--step-over", "0.03", "--out", str(tmp_path / "x"),
                 "--force", "strong"]) == 2
    assert "force mode 'strong': give 'field', 'mean' or a force in newtons" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["--step-over", "0.05"], "step-over 50.00 mm is larger than the tool footprint 30.00 mm"),
    (["--step-over", "0.002", "--tool", "pen", "--footprint", "0.001"], "larger than the tool footprint 1.00 mm"),
    (["--step-over", "0.01", "--start", "0.6", "0.0", "0.2"], "both --start and --goal"),
    (["--step-over", "0.01", "--width", "0.02"], "--width needs --start and --goal"),
])
def test_cli_refuses_bad_requests_in_one_line(model_file, tmp_path, capsys, args, message) -> None:
    rc = main(["coverage", "--model", str(model_file), "--out", str(tmp_path / "x"), *args])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "x" / "coverage.json").exists()


# ---------------------------------------------------------------------- the generator's service


@pytest.fixture(scope="module")
def generator(model_file, tmp_path_factory, module_ros_domain):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from bag_ros_helpers import Probe, read_log, start_node, stop_process
    from geo_dmp_ros.nodes.status import parse_status

    log = tmp_path_factory.mktemp("coverage_gen") / "gen.log"
    proc = start_node("trajectory_generator", module_ros_domain, {"model_path": str(model_file), "feed": 0.05}, log)
    probe = Probe(module_ros_domain)
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    status: list[str] = []
    probe.node.create_subscription(String, "/trajectory_generator/status", lambda m: status.append(parse_status(m.data).text), latched)
    try:
        assert probe.spin_until(lambda: any("model loaded" in s for s in status), 30), read_log(log)
        yield probe, status, proc
    finally:
        probe.close()
        stop_process(proc)
        assert proc.poll() is not None


def _call(probe, service, start, goal, tolerance=0.0):
    from nav_msgs.srv import GetPlan

    client = probe.node.create_client(GetPlan, service)
    assert client.wait_for_service(timeout_sec=20)
    req = GetPlan.Request()
    for pose, xyz in ((req.start, start), (req.goal, goal)):
        pose.header.frame_id = "world"
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in xyz)
    req.tolerance = float(tolerance)
    fut = client.call_async(req)
    probe.executor.spin_until_future_complete(fut, timeout_sec=30)
    assert fut.done()
    probe.node.destroy_client(client)
    return fut.result().plan


def _set_width(probe, width: float) -> None:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = probe.node.create_client(SetParameters, "/trajectory_generator/set_parameters")
    assert client.wait_for_service(timeout_sec=10)
    req = SetParameters.Request(parameters=[Parameter(name="coverage_width", value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=width))])
    fut = client.call_async(req)
    probe.executor.spin_until_future_complete(fut, timeout_sec=10)
    assert fut.result().results[0].successful
    probe.node.destroy_client(client)


@pytest.mark.cell
def test_plan_coverage_service_answers_start_goal_pairs(generator, model) -> None:
    from nav_msgs.msg import Path as PathMsg
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    probe, status, proc = generator
    a, b = _local(-0.1, 0.0), _local(0.1, 0.0)
    t0 = time.monotonic()
    path = _call(probe, "/trajectory_generator/plan_coverage", a, b, tolerance=0.015)
    answer_s = time.monotonic() - t0
    core = plan_coverage(model, 0.015, start=a, goal=b, feed=0.05)
    pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in path.poses])
    assert len(pts) == 2 * len(core.passes), (len(pts), len(core.passes))
    np.testing.assert_allclose(pts[0::2], [p.start for p in core.passes], atol=1e-6)
    np.testing.assert_allclose(pts[1::2], [p.goal for p in core.passes], atol=1e-6)
    assert answer_s < 15.0
    assert probe.spin_until(lambda: any(s.startswith("planned: coverage") for s in status), 5), status
    said = [s for s in status if s.startswith("planned: coverage")][-1]
    assert f"{len(core.passes)} passes" in said and "% of" in said and "footprint 30.0 mm" in said
    # The same pairs latched on grind/coverage, for a client that did not ask.
    got: list = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe.node.create_subscription(PathMsg, "grind/coverage", got.append, latched)
    assert probe.spin_until(lambda: bool(got), 10)
    assert len(got[-1].poses) == len(pts)
    # Each pair is a valid plan_grind request, which still plans a single pass as before.
    one = _call(probe, "/trajectory_generator/plan_grind", pts[2], pts[3])
    assert len(one.poses) == len(core.passes[1].plan)
    # A rectangle via the coverage_width parameter; tolerance 0 = half the footprint.
    _set_width(probe, 0.03)
    try:
        rect = _call(probe, "/trajectory_generator/plan_coverage", _local(-0.05, 0.0), _local(0.05, 0.0))
    finally:
        _set_width(probe, 0.0)
    assert len(rect.poses) == 6
    # Automatic direction: all-zero start and goal.
    auto = _call(probe, "/trajectory_generator/plan_coverage", (0, 0, 0), (0, 0, 0), tolerance=0.03)
    assert len(auto.poses) == 2 * len(plan_coverage(model, 0.03).passes)
    assert proc.poll() is None


@pytest.mark.parametrize("start, goal, tolerance, reason", [
    ((-0.1, 0.0), (0.1, 0.0), 0.05, "larger than the tool footprint 30.0"),
    ((0.0, 0.3), (0.1, 0.0), 0.01, "outside the demonstrated region"),
])
@pytest.mark.cell
def test_plan_coverage_refusals_say_why(generator, start, goal, tolerance, reason) -> None:
    probe, status, _ = generator
    n = len(status)
    path = _call(probe, "/trajectory_generator/plan_coverage", _local(*start), _local(*goal), tolerance)
    assert len(path.poses) == 0
    assert probe.spin_until(lambda: len(status) > n, 5)
    assert status[-1].startswith("refused: coverage:") and reason in status[-1].replace("mm", ""), status[-1]


# ----------------------------------------------------------------------------------- in the cell

BAGS = ROOT / "bags" / "curved_raster"


def _sh(*args, timeout=180, env=None):
    env = dict(env or os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=env)


@pytest.mark.cell
@pytest.mark.skipif(not BAGS.is_dir(), reason="bags/curved_raster not shipped")
def test_grind_coverage_runs_two_passes_in_the_cell(tmp_path, ros_domain) -> None:
    from geo_dmp_ros.io.bag_demo import read_demo_passes

    run = tmp_path / "cell"
    up = _sh(ROOT / "scripts/cell_up.sh", run, "--part", "curved", "--tool", "disc", "--domain", ros_domain,
             "--record-topics", "ft_sensor/wrench,tool_pose", "--lockstep", timeout=240)
    try:
        assert up.returncode == 0, up.stderr
        for node, params in (("surface_encoder", [f"demo_dir:={BAGS}", f"model_path:={run}/model.npz"]),
                             ("trajectory_generator", ["feed:=0.03"]),
                             ("dmp_stepper", ["tool_frame:=tool_disc_tcp"])):
            args = [ROOT / "scripts/start_node.sh", run, node]
            for p in params:
                args += ["-p", p]
            assert _sh(*args).returncode == 0
        env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain),
                   GEO_DMP_LOCKSTEP="1")
        py = [sys.executable, "-m"]
        assert _sh(*py, "geo_dmp_ros.tools.wait_for", "--quiet", "--timeout", "90", "--services",
                   "/surface_encoder/encode", "/trajectory_generator/plan_coverage", "/dmp_stepper/start",
                   env=env, timeout=120).returncode == 0
        enc = _sh(*py, "geo_dmp_ros.tools.call_trigger", "/surface_encoder/encode", "--timeout", "300", env=env,
                  timeout=320)
        assert enc.returncode == 0, enc.stderr
        bag = Path(_sh(*py, "geo_dmp_ros.tools.call_trigger", "/demo_recorder/start", "--timeout", "10",
                       env=env).stdout.split()[0])
        part = get_freeform_part("curved")
        a, b = part.point(0.65, -0.03), part.point(0.65, 0.03)
        t0 = time.monotonic()
        g = _sh(ROOT / ".venv/bin/geo-dmp", "grind", "--coverage", "--step-over", "0.015", "--width", "0.015",
                "--start", *a, "--goal", *b, env=env, timeout=240)
        took = time.monotonic() - t0
        _sh(*py, "geo_dmp_ros.tools.call_trigger", "/demo_recorder/stop", "--timeout", "10", env=env)
        assert g.returncode == 0, g.stdout + g.stderr
        assert "pass 1/2 done" in g.stdout and "pass 2/2 done" in g.stdout, g.stdout
        assert "coverage: 2/2 passes done" in g.stdout and "lifted off: yes" in g.stdout, g.stdout
        # The recording holds two pressing runs, one on each line (x = 0.65, then 0.636 to the
        # left of +y), run back and forth; between them and after the last the tool was in the air.
        passes = read_demo_passes(bag)
        assert len(passes) == 2, [len(p) for p in passes]
        for p, x, dy in zip(passes, (0.65, 0.65 - 0.015), (1, -1)):
            assert np.abs(np.median(p.p[:, 0]) - x) < 2e-3, np.median(p.p[:, 0])
            assert np.sign(p.p[-1, 1] - p.p[0, 1]) == dy
            assert np.ptp(p.p[:, 1]) > 0.04
        print(f"grind --coverage took {took:.1f} s:\n{g.stdout}")

        # A jobs file from one process: a service call that fails (the recorder's status while
        # it does not record), a grind off the support (refused; the controller's fault cleared),
        # then a short grind, recorded to its own bag: the list goes on after each failure.
        jobs = tmp_path / "jobs.txt"
        c, d = part.point(0.63, -0.02), part.point(0.63, 0.02)
        off = part.point(0.95, 0.4)
        jobs.write_text(f"status call /demo_recorder/status timeout=10\n"
                        f"off grind {' '.join(map(str, (*off, *c)))}\nshort grind {' '.join(map(str, (*c, *d)))}\n")
        j = _sh(ROOT / ".venv/bin/geo-dmp", "grind", "--jobs", jobs, "--record", env=env, timeout=240)
        assert j.returncode == 1, j.stdout + j.stderr
        lines = j.stdout.splitlines()
        assert "job off: started" in lines and "job short: started" in lines, j.stdout
        assert any(s.startswith("job status: FAILED in") and "not recording" in s for s in lines), j.stdout
        assert not any(s.startswith("job status: /impedance_controller/") for s in lines), j.stdout
        assert any(s.startswith("job off: FAILED in") and "plan refused" in s for s in lines), j.stdout
        assert any(s.startswith("job off: /impedance_controller/reset_fault: ") for s in lines), j.stdout
        assert any(s.startswith("job short: done in") for s in lines), j.stdout
        assert lines[-1] == "jobs: 1/3 done; failed: status, off", j.stdout
        recorded = [s.split("recording to ", 1)[1] for s in lines if s.startswith("job short: recording to ")]
        assert len(recorded) == 1, j.stdout
        short = read_demo_passes(Path(recorded[0]))
        assert len(short) == 1 and np.ptp(short[0].p[:, 1]) > 0.02, [len(p) for p in short]
        assert np.abs(np.median(short[0].p[:, 0]) - 0.63) < 2e-3
        print(f"grind --jobs:\n{j.stdout}")
    finally:
        down = _sh(ROOT / "scripts/cell_down.sh", run, timeout=60)
        assert down.returncode == 0, down.stderr
        assert not list((run / "pids").glob("*.pid"))
