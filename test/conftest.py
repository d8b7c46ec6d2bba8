"""Shared fixtures: short demonstrations so the skill tests stay fast; ROS_DOMAIN_IDs.

A test that starts ROS 2 processes takes its ROS_DOMAIN_ID from a fixture, never a constant:

- ``ros_domain``: an id for the test (function scope);
- ``module_ros_domain``: an id for a module-scoped fixture (a cell shared by a module's tests);
- ``new_ros_domain``: a factory, ``new_ros_domain()`` gives another id on each call, all held
  until the test ends (a test that runs two cells side by side);
- ``ros_domains``: the session's :class:`ros_domains.DomainPool` (``with ros_domains.hold() as d:``).

Each id is held with a lock file in /tmp/geo_dmp_ros_domains (ros_domains.py) until the fixture
is torn down, so no other test and no other run of the suite on this machine has it meanwhile.

DDS stays on this machine, over UDP loopback, for this process's probes and every process a test
starts with this environment (``apply_local_dds``: what scripts/env.sh sets, also when pytest
runs without it).
"""
import os
import warnings

import pytest

from geo_dmp_ros.core.craftsman import CHAMFER_EXPERIMENT_STYLE, chamfer_demonstration
from geo_dmp_ros.dds_env import apply_local_dds
from ros_domains import DomainPool

apply_local_dds(os.environ)  # before any test initializes rclpy

#: The chamfer experiment's craftsman, faster and with shorter rests: a short demonstration.
SHORT_CHAMFER = CHAMFER_EXPERIMENT_STYLE.replace(feed_speed=(0.06, 0.06), rest=0.4)


@pytest.fixture(scope="session")
def chamfer_short():
    """A faster (60 mm/s) chamfer demonstration at 1 kHz with rests: (noisy, clean)."""
    return chamfer_demonstration(style=SHORT_CHAMFER)


@pytest.fixture(scope="session")
def chamfer_clean_short():
    """The same without sensor noise."""
    return chamfer_demonstration(style=SHORT_CHAMFER.noise_free())[0]


@pytest.fixture(scope="session")
def ros_domains():
    """The pool the ROS_DOMAIN_IDs of this run come from."""
    pool = DomainPool()
    try:
        yield pool
    finally:
        pool.release_all()


@pytest.fixture()
def ros_domain(ros_domains: DomainPool):
    """A ROS_DOMAIN_ID held for this test."""
    with ros_domains.hold() as domain:
        yield domain


@pytest.fixture(scope="module")
def module_ros_domain(ros_domains: DomainPool):
    """A ROS_DOMAIN_ID held for this module's tests (for module-scoped fixtures that start nodes)."""
    with ros_domains.hold() as domain:
        yield domain


@pytest.fixture()
def new_ros_domain(ros_domains: DomainPool):
    """``new_ros_domain()``: one more ROS_DOMAIN_ID on each call, all held until the test ends."""
    taken: list[int] = []

    def new() -> int:
        taken.append(ros_domains.acquire())
        return taken[-1]

    try:
        yield new
    finally:
        for domain in taken:
            ros_domains.release(domain)


@pytest.fixture(autouse=True, scope="module")
def normal_scheduling_after_each_module(request):
    """A test that leaves this process at SCHED_FIFO (a probe promoted and not restored) would
    hand it to every process a later test starts, and their niceness would not hold. The suite
    found one: test_cell_conversions.py left a thread at SCHED_FIFO. After each module (its own
    module-scoped probes may stay promoted across its tests), every thread goes back to normal
    scheduling, with a warning that names the module."""
    yield
    leaked = []
    for tid in os.listdir("/proc/self/task"):
        try:
            if os.sched_getscheduler(int(tid)) != os.SCHED_OTHER:
                os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
                leaked.append(tid)
        except OSError:  # the thread ended meanwhile
            pass
    if leaked:
        warnings.warn(f"{request.node.nodeid} left {len(leaked)} thread(s) at real-time scheduling; reset")
