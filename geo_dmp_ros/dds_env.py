"""DDS on this machine only, over UDP loopback: the environment every node of a simulated cell gets.

Fast DDS 2.14's shared-memory transport can leave a node restarted after a SIGKILL deaf to the
processes that outlived the killed one (eProsima/Fast-DDS#5053: the new process takes over the
dead one's port, and a peer that still holds the old segment, or regenerates it under load,
writes where nobody reads). rmw_fastrtps's ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` always
adds that transport, so the project's scripts, benches and tests do not use it: they set
``SYSTEM_DEFAULT`` (rmw leaves the participant to Fast DDS) and load
``config/fastdds_localhost_udp.xml`` (UDPv4 on 127.0.0.1 only, unicast discovery of up to 32
participants per domain on this machine, no multicast), which keeps discovery on this machine
as ``LOCALHOST`` does. Measured cost (docs/faults.md, "DDS on this machine"): none beyond the
spread of the bench for the whole cell; per node about 0.03 of a core more or less.

An environment that already chooses a discovery range, or its own Fast DDS profile, is left as
it is: a real cell across machines sets ``SUBNET`` or ``ROS_STATIC_PEERS`` itself.
"""
from __future__ import annotations

import os
from collections.abc import Mapping, MutableMapping
from pathlib import Path

from .config_paths import config_file

RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
PROFILE_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"
#: The Fast DDS profile: UDP loopback only (no shared memory), discovery on this machine.
PROFILE_NAME = "fastdds_localhost_udp.xml"


def apply_local_dds(env: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """Give ``env`` (e.g. ``os.environ``, before rclpy is initialized) DDS on this machine, in
    place, and return it.

    Unset range and profile: ``SYSTEM_DEFAULT`` with :data:`PROFILE_NAME` (UDP loopback). A
    profile of the caller's own and no range: ``LOCALHOST``, as before this module. A range
    already set: nothing changes.
    """
    if env.get(RANGE_VAR):
        return env
    if env.get(PROFILE_VAR):
        env[RANGE_VAR] = "LOCALHOST"
        return env
    env[RANGE_VAR] = "SYSTEM_DEFAULT"
    env[PROFILE_VAR] = str(config_file(PROFILE_NAME))
    return env


def local_dds_env(base: Mapping[str, str] | None = None, **overrides: str) -> dict[str, str]:
    """A copy of ``base`` (default ``os.environ``) with :func:`apply_local_dds` applied, then
    ``overrides`` (e.g. ``ROS_DOMAIN_ID="42"``): the environment for a child node."""
    env = dict(os.environ if base is None else base)
    apply_local_dds(env)
    env.update(overrides)
    return env


def may_use_shared_memory(env: Mapping[str, str] | None = None) -> bool:
    """Whether processes on ``env`` (default ``os.environ``) may talk over Fast DDS's shared
    memory: False only for this module's UDP profile with ``SYSTEM_DEFAULT``."""
    env = os.environ if env is None else env
    profile = env.get(PROFILE_VAR, "")
    return not (env.get(RANGE_VAR) == "SYSTEM_DEFAULT" and profile
                and Path(profile).name == PROFILE_NAME)
