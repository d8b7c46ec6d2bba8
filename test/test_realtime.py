"""nodes/realtime: the PM QoS CPU wake-up latency request that goes with a real-time promotion."""
import os
import struct

import pytest

from geo_dmp_ros.nodes import realtime


def _requested(path) -> int:
    return struct.unpack("i", path.read_bytes())[0]


def test_the_request_writes_the_latency_and_holds_until_closed(tmp_path, monkeypatch):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    monkeypatch.delenv(realtime.CPU_LATENCY_ENV, raising=False)
    fd, refused = realtime.request_cpu_latency(str(device))
    assert refused == "" and fd is not None
    os.fstat(fd)  # still open: the request holds
    os.close(fd)
    assert _requested(device) == realtime.CPU_LATENCY_US == 0

    monkeypatch.setenv(realtime.CPU_LATENCY_ENV, "25")
    device.write_bytes(b"")
    fd, refused = realtime.request_cpu_latency(str(device))
    os.close(fd)
    assert refused == "" and _requested(device) == 25


@pytest.mark.parametrize("value, says", [("off", "off"), ("fast", "neither a number"), ("-3", "negative")])
def test_the_environment_turns_the_request_off_or_is_refused_with_a_reason(tmp_path, monkeypatch, value, says):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    monkeypatch.setenv(realtime.CPU_LATENCY_ENV, value)
    fd, refused = realtime.request_cpu_latency(str(device))
    assert fd is None and says in refused
    assert device.read_bytes() == b""  # nothing was requested


def test_a_missing_device_is_a_reason_not_an_error(tmp_path, monkeypatch):
    monkeypatch.delenv(realtime.CPU_LATENCY_ENV, raising=False)
    fd, refused = realtime.request_cpu_latency(str(tmp_path / "absent"))
    assert fd is None and "not permitted" in refused and "absent" in refused


def test_a_promotion_holds_the_request_and_its_restore_releases_it(monkeypatch):
    monkeypatch.setenv(realtime.CPU_LATENCY_ENV, "off")
    off = realtime.promote_threads(1)
    try:
        assert off.latency_fd is None
        assert off.latency_refused == ("off" if off.caller else "")
    finally:
        realtime.restore_threads(off)
    monkeypatch.delenv(realtime.CPU_LATENCY_ENV)
    promotion = realtime.promote_threads(1)
    try:
        if not promotion.caller:  # no SCHED_FIFO here: nothing else is asked either
            assert promotion.refused and promotion.latency_fd is None
        else:
            assert (promotion.latency_fd is not None) != bool(promotion.latency_refused)
            fd = promotion.latency_fd
    finally:
        realtime.restore_threads(promotion)
    assert promotion.latency_fd is None and not promotion.caller
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    if promotion.refused == "" and not promotion.latency_refused:
        with pytest.raises(OSError):
            os.fstat(fd)  # closed: the request is released
