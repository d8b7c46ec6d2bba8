"""The ROS_DOMAIN_ID allocator (test/ros_domains.py) and its fixtures (conftest.py): ids differ,
an id another process holds is skipped, a released id is free again, and running out says so."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ros_domains import BENCH_DEFAULTS, DOMAIN_IDS, DomainPool, NoFreeDomain

#: Holds an exclusive flock on argv[1] until its stdin is closed (another run of the suite).
HOLDER = """
import fcntl, os, sys
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT, 0o666)
fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
print("held", flush=True)
sys.stdin.read()
"""
#: Prints whether argv[1] can be locked now (and lets it go at once).
PROBE = """
import fcntl, os, sys
fd = os.open(sys.argv[1], os.O_RDONLY)
try:
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    print("free")
except BlockingIOError:
    print("held")
"""


def _held_elsewhere(lock: Path) -> bool:
    """Whether another process finds ``lock`` locked."""
    out = subprocess.run([sys.executable, "-c", PROBE, str(lock)], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip() == "held"


@pytest.fixture()
def holder(tmp_path: Path):
    """``holder(path)``: a process that holds ``path``'s lock until the test ends (or ``.stop()``)."""
    procs: list[subprocess.Popen] = []

    def start(path: Path) -> subprocess.Popen:
        proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(path)], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)
        procs.append(proc)
        assert proc.stdout.readline().strip() == "held"
        return proc

    try:
        yield start
    finally:
        for proc in procs:
            _stop_holder(proc)


def _stop_holder(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.stdin.close()  # it reads stdin to its end, then exits and its lock goes
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def test_the_pool_is_ros_s_range_without_zero_and_the_benches_defaults() -> None:
    from geo_dmp_ros.bench.sim import BENCH_DOMAIN_ID as sim
    from geo_dmp_ros.cli.bag_cmds import BENCH_DOMAIN_ID as recorder
    from geo_dmp_ros.cli.cell_cmds import DEFAULT_DOMAINS, parse_domains
    from geo_dmp_ros.cli.fault_cmds import BENCH_DOMAIN_ID as faults
    from geo_dmp_ros.cli.node_cmds import BENCH_DOMAIN_ID as nodes

    benches = {sim, recorder, faults, nodes, *parse_domains(DEFAULT_DOMAINS)}
    assert benches == set(BENCH_DEFAULTS)
    assert list(DOMAIN_IDS) == [d for d in range(1, 102) if d not in benches]


def test_two_allocations_differ_and_are_held(tmp_path: Path) -> None:
    pool = DomainPool(tmp_path, range(1, 11))
    a, b = pool.acquire(), pool.acquire()
    assert a != b and pool.held == sorted([a, b])
    assert _held_elsewhere(tmp_path / f"{a}.lock") and _held_elsewhere(tmp_path / f"{b}.lock")
    # A second pool on the same lock files (another run of the suite) gets neither.
    other = DomainPool(tmp_path, range(1, 11))
    got = {other.acquire() for _ in range(8)}
    assert not got & {a, b} and len(got) == 8
    with pytest.raises(NoFreeDomain):
        other.acquire()
    other.release_all()
    pool.release_all()
    assert pool.held == [] and not _held_elsewhere(tmp_path / f"{a}.lock")


def test_an_id_held_by_another_process_is_skipped(tmp_path: Path, holder) -> None:
    proc = holder(tmp_path / "5.lock")
    pool = DomainPool(tmp_path, [5, 6])
    assert pool.acquire() == 6  # wherever it starts, 5 is taken
    with pytest.raises(NoFreeDomain, match="1 by this process: 6"):
        pool.acquire()
    _stop_holder(proc)  # that process ends: its lock goes with it
    assert pool.acquire() == 5


def test_release_makes_an_id_free_again(tmp_path: Path) -> None:
    pool = DomainPool(tmp_path, [7])
    with pool.hold() as domain:
        assert domain == 7 and _held_elsewhere(tmp_path / "7.lock")
        with pytest.raises(NoFreeDomain):
            pool.acquire()
    assert pool.held == [] and not _held_elsewhere(tmp_path / "7.lock")
    assert pool.acquire() == 7
    pool.release(7)


def test_a_released_id_is_not_taken_again_at_once(tmp_path: Path) -> None:
    """Round-robin: the next id goes first (a domain a test just used, SIGKILLed processes and
    all, waits until the pool has gone round)."""
    pool = DomainPool(tmp_path, range(1, 4))
    seen = []
    for _ in range(3):
        with pool.hold() as domain:
            seen.append(domain)
    assert sorted(seen) == [1, 2, 3]


def test_exhaustion_is_one_clear_error(tmp_path: Path, holder) -> None:
    holder(tmp_path / "3.lock")
    pool = DomainPool(tmp_path, [2, 3])
    assert pool.acquire() == 2
    with pytest.raises(NoFreeDomain) as err:
        pool.acquire()
    msg = str(err.value)
    assert msg.startswith("no free ROS_DOMAIN_ID: all 2 of 2-3 are held (1 by this process: 2; the rest by other "
                          "processes"), msg
    assert str(tmp_path) in msg and "Another run of the suite" in msg, msg


def test_the_fixtures_hand_out_held_distinct_ids(ros_domains, ros_domain, module_ros_domain, new_ros_domain) -> None:
    extra = new_ros_domain(), new_ros_domain()
    ids = [ros_domain, module_ros_domain, *extra]
    assert len(set(ids)) == 4 and all(i in DOMAIN_IDS for i in ids)
    assert set(ids) <= set(ros_domains.held)
    assert all(_held_elsewhere(ros_domains.lock_dir / f"{i}.lock") for i in ids)
