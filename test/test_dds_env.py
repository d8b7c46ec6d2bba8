"""DDS on this machine over UDP loopback (geo_dmp_ros/dds_env.py): which environment gets what,
and that a node on the profile talks to others and opens no Fast DDS shared-memory port."""
from __future__ import annotations

import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from geo_dmp_ros.config_paths import config_file
from geo_dmp_ros.dds_env import (PROFILE_NAME, PROFILE_VAR, RANGE_VAR, apply_local_dds, local_dds_env,
                                 may_use_shared_memory)

ROOT = Path(__file__).resolve().parents[1]
NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def test_an_unset_environment_gets_the_udp_profile() -> None:
    env = apply_local_dds({"PATH": "/bin"})
    assert env[RANGE_VAR] == "SYSTEM_DEFAULT"
    assert Path(env[PROFILE_VAR]) == config_file(PROFILE_NAME) and Path(env[PROFILE_VAR]).is_file()
    assert env["PATH"] == "/bin"


def test_a_chosen_range_or_profile_is_kept() -> None:
    assert apply_local_dds({RANGE_VAR: "SUBNET"}) == {RANGE_VAR: "SUBNET"}  # a real cell across machines
    own = {PROFILE_VAR: "/etc/my_fastdds.xml"}
    assert apply_local_dds(own) == {PROFILE_VAR: "/etc/my_fastdds.xml", RANGE_VAR: "LOCALHOST"}
    env = local_dds_env({RANGE_VAR: "LOCALHOST"}, ROS_DOMAIN_ID="7")
    assert env == {RANGE_VAR: "LOCALHOST", "ROS_DOMAIN_ID": "7"}


def test_which_environments_may_use_shared_memory() -> None:
    assert not may_use_shared_memory(apply_local_dds({}))
    assert may_use_shared_memory({RANGE_VAR: "LOCALHOST"}) and may_use_shared_memory({})
    assert may_use_shared_memory({RANGE_VAR: "SYSTEM_DEFAULT", PROFILE_VAR: "/etc/my_fastdds.xml"})


def test_env_sh_sets_what_apply_local_dds_sets() -> None:
    """scripts/env.sh (for the shell scripts) and dds_env (for Python) make the same choice."""
    def sourced(**preset: str) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if k not in (RANGE_VAR, PROFILE_VAR)} | preset
        out = subprocess.run(["bash", "-c", f'source "{ROOT}/scripts/env.sh"; '
                              f'echo "${RANGE_VAR}|${{{PROFILE_VAR}:-}}"'],
                             env=env, capture_output=True, text=True, check=True).stdout.strip()
        return dict(zip((RANGE_VAR, PROFILE_VAR), out.split("|")))

    python = apply_local_dds({})
    shell = sourced()
    assert shell[RANGE_VAR] == python[RANGE_VAR] == "SYSTEM_DEFAULT"
    assert Path(shell[PROFILE_VAR]).resolve() == (ROOT / "config" / PROFILE_NAME).resolve()
    assert sourced(**{RANGE_VAR: "SUBNET"}) == {RANGE_VAR: "SUBNET", PROFILE_VAR: ""}
    assert sourced(**{PROFILE_VAR: "/x.xml"}) == {RANGE_VAR: "LOCALHOST", PROFILE_VAR: "/x.xml"}


def test_the_profile_is_udp_on_loopback_only() -> None:
    root = ET.parse(config_file(PROFILE_NAME)).getroot()
    transports = root.findall(f".//{NS}transport_descriptor")
    assert [t.findtext(f"{NS}type") for t in transports] == ["UDPv4"]
    assert [a.text for a in transports[0].iter(f"{NS}address")] == ["127.0.0.1"]
    participant = root.find(f".//{NS}participant")
    assert participant.get("is_default_profile") == "true"
    assert participant.findtext(f"{NS}rtps/{NS}useBuiltinTransports") == "false"
    builtin = participant.find(f"{NS}rtps/{NS}builtin")
    assert builtin.find(f"{NS}metatrafficMulticastLocatorList") is None  # no multicast discovery
    peers = [a.text for a in builtin.iter(f"{NS}address")]
    assert peers == ["127.0.0.1", "127.0.0.1"]  # the unicast locator and the initial peer


TALKER = """
import signal, sys, time, rclpy
from std_msgs.msg import String
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))  # end cleanly: no port left behind
rclpy.init()
node = rclpy.create_node("dds_env_talker")
pub = node.create_publisher(String, "dds_env_chatter", 10)
end = time.monotonic() + float(sys.argv[1])
while not stop and time.monotonic() < end:
    pub.publish(String(data="hello"))
    time.sleep(0.01)
node.destroy_node()
rclpy.shutdown()
"""


def _shm_ports(domain: int) -> dict[str, float]:
    """Fast DDS shared-memory port files of ``domain`` (its RTPS ports: 7400 + 250 x domain
    and the 250 above) -> modification time."""
    lo = 7400 + 250 * domain
    ports: dict[str, float] = {}
    for p in Path("/dev/shm").glob("fastrtps_port*"):
        digits = p.name[len("fastrtps_port"):].split("_")[0]
        if digits.isdigit() and lo <= int(digits) < lo + 250:
            ports[p.name] = p.stat().st_mtime
    return ports


def _talk(domain: int, env: dict[str, str]) -> tuple[int, set[str]]:
    """Run the talker with ``env`` on ``domain`` while a probe in this process (on this
    process's environment: the profile) listens: (messages heard, shared-memory port files of
    the domain created or written meanwhile)."""
    pytest.importorskip("rclpy")
    from std_msgs.msg import String

    from bag_ros_helpers import Probe

    before = _shm_ports(domain)
    t0 = time.time()
    probe = Probe(domain, "dds_env_listener")
    heard: list[str] = []
    talker = None
    try:
        probe.node.create_subscription(String, "dds_env_chatter", lambda m: heard.append(m.data), 10)
        talker = subprocess.Popen([sys.executable, "-c", TALKER, "30"], env=dict(env, ROS_DOMAIN_ID=str(domain)))
        probe.spin_until(lambda: len(heard) >= 20, 30.0)
        touched = {name for name, mtime in _shm_ports(domain).items() if before.get(name) != mtime or mtime >= t0}
    finally:
        if talker is not None:
            talker.terminate()
            try:
                talker.wait(10)
            except subprocess.TimeoutExpired:
                talker.kill()
                talker.wait(10)
        probe.close()
    return len(heard), touched


@pytest.mark.cell
def test_a_node_on_the_profile_talks_and_opens_no_shared_memory(ros_domain: int) -> None:
    heard, touched = _talk(ros_domain, local_dds_env())
    assert heard >= 20
    assert not touched, touched
    # The check can fail: rmw's LOCALHOST adds the shared-memory transport, whose port files appear.
    shm = {k: v for k, v in os.environ.items() if k != PROFILE_VAR} | {RANGE_VAR: "LOCALHOST"}
    heard, touched = _talk(ros_domain, shm)
    assert heard >= 20  # and it still talks to a node on the profile (over UDP)
    assert touched
