"""Replay into the encoder: bag_player processes publish shipped demonstration bags as live data,
surface_encoder captures them off the wire (no bag file in between), cuts the stream into passes
and encodes a model that matches the one encoded from the bag files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bag_ros_helpers import Probe, read_log, start_node, stop_process, wait_exit
from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.surface_model import encode
from geo_dmp_ros.io.surface_model_file import load_surface_model
from geo_dmp_ros.nodes.surface_encoder import read_demonstrations

pytestmark = pytest.mark.cell

#: The middle three of the five shipped raster passes (two of them run backwards), 34 s of replay.
BAGS = sorted((Path(__file__).resolve().parents[1] / "bags" / "curved_raster").glob("pass_*"))[1:4]
#: Recorded speed: at 2.5x (a 2.5 kHz wrench) a busy machine made the encoder's Python executor
#: drop enough wrenches to move the force field by 0.6 N.
RATE = 1.0


@pytest.fixture(scope="module")
def encoder(tmp_path_factory, module_ros_domain):
    tmp = tmp_path_factory.mktemp("replay_encode")
    proc = start_node("surface_encoder", module_ros_domain,
                      {"model_path": str(tmp / "model.npz"), "load_on_start": False}, tmp / "enc.log")
    probe = Probe(module_ros_domain)
    try:
        yield {"tmp": tmp, "probe": probe, "proc": proc}
    finally:
        probe.close()
        stop_process(proc)


def replay(tmp: Path, bag: Path, domain: int) -> None:
    log = tmp / f"play_{bag.name}.log"
    # wait_for_subscribers: the encoder's subscriptions are matched before the first message
    # goes out (a busy machine takes seconds to discover a new process).
    player = start_node("bag_player", domain, {"bag": str(bag), "rate": RATE, "exit_when_done": True,
                                               "wait_for_subscribers": 1}, log)
    try:
        assert wait_exit(player, 60) == 0, read_log(log)
    finally:
        stop_process(player)


def test_capture_refuses_out_of_order_calls_and_empty_captures(encoder):
    probe = encoder["probe"]
    # The probe's first call to the fresh encoder: a refusal, safe to send twice (see Probe.call).
    res = probe.call("/surface_encoder/capture_stop", timeout=20, resend=True)
    assert not res.success and "no capture is running" in res.message
    assert probe.call("/surface_encoder/capture_start").success
    res = probe.call("/surface_encoder/capture_start")
    assert not res.success and "already running" in res.message
    res = probe.call("/surface_encoder/encode")
    assert not res.success and "capture is running" in res.message
    res = probe.call("/surface_encoder/capture_stop")
    assert not res.success and "nothing to encode" in res.message and "0 captured passes kept" in res.message
    res = probe.call("/surface_encoder/encode")
    assert not res.success and "no demonstrations given" in res.message


def test_replayed_bags_encode_the_same_model_as_the_bag_files(encoder, module_ros_domain):
    probe, tmp = encoder["probe"], encoder["tmp"]
    assert len(BAGS) == 3
    res = probe.call("/surface_encoder/capture_start", timeout=20)
    assert res.success, res.message
    for bag in BAGS:
        replay(tmp, bag, module_ros_domain)
    res = probe.call("/surface_encoder/capture_stop", timeout=30)
    assert res.success, res.message + read_log(tmp / "enc.log")
    captured = res.message
    assert res.message.startswith("captured 3 passes") and "header times" in res.message, res.message
    # The model below is the files' only if the capture has every message (a lost wrench moves
    # the force field): the writers' sequence numbers say so.
    assert "(none lost on the way)" in res.message, res.message
    res = probe.call("/surface_encoder/encode", timeout=180)
    assert res.success and "encoded 3 demonstrations" in res.message, res.message + read_log(tmp / "enc.log")

    live = load_surface_model(tmp / "model.npz")
    files = encode(read_demonstrations([str(b) for b in BAGS], []))
    # Compare over the file model's support, in world terms: the file model's surface points,
    # their height above the live model's surface, and both models' force and orientation there.
    lo, hi = files.support.uv.min(axis=0), files.support.uv.max(axis=0)
    u, v = np.meshgrid(np.linspace(lo[0], hi[0], 40), np.linspace(lo[1], hi[1], 40))
    uv = np.column_stack([u.ravel(), v.ravel()])
    uv = uv[files.support.contains(uv)]
    assert len(uv) > 200
    p_f, q_f, f_f, _ = files.query(uv, check=False)
    uv_live, gap = live.project(p_f)
    both = live.support.contains(uv_live)
    assert both.mean() > 0.95, f"the supports differ ({both.mean():.2f} of the grid in both); {captured}"
    _p, q_l, f_l, _ = live.query(uv_live[both], check=False)
    gap, f_f, q_f = np.abs(gap[both]), f_f[both], q_f[both]
    print(f"{captured}\nlive vs files over {both.sum()} points: surface {gap.max() * 1e3:.4f} mm, force {np.abs(f_l - f_f).max():.4f} N, "
          f"orientation {quat.angle_error_deg(q_f, q_l).max():.4f} deg")
    assert gap.max() < 1e-4, f"surface differs by up to {gap.max() * 1e3:.3f} mm"
    assert np.abs(f_l - f_f).max() < 0.3
    assert quat.angle_error_deg(q_f, q_l).max() < 0.5

    # The captured passes stay for the next encode until cleared.
    res = probe.call("/surface_encoder/capture_clear")
    assert res.success and res.message.startswith("3 captured passes forgotten")
