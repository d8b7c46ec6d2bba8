"""call_trigger's per-call timeouts (SERVICE@SECONDS), checked before any ROS is touched."""
from __future__ import annotations

import subprocess
import sys

import pytest

from geo_dmp_ros.tools.call_trigger import split_timeout


def test_a_service_may_carry_its_own_timeout():
    assert split_timeout("/demo_recorder/stop@10", 300.0) == ("/demo_recorder/stop", 10.0)
    assert split_timeout("/demo_recorder/stop@0.5", 300.0) == ("/demo_recorder/stop", 0.5)
    assert split_timeout("/demonstrator/demonstrate", 300.0) == ("/demonstrator/demonstrate", 300.0)


@pytest.mark.parametrize("arg", ["/a/b@", "/a/b@x", "/a/b@0", "/a/b@-3", "@5"])
def test_a_bad_timeout_is_refused_with_its_reason(arg):
    with pytest.raises(ValueError, match="SECONDS|seconds"):
        split_timeout(arg, 10.0)
    out = subprocess.run([sys.executable, "-m", "geo_dmp_ros.tools.call_trigger", arg], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and arg in out.stderr, out.stderr
