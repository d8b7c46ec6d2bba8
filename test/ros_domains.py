"""ROS_DOMAIN_IDs for the multi-process tests, each held by one test at a time across processes.

A :class:`DomainPool` hands out ids from 1-101 but the benches' defaults (the valid
ROS_DOMAIN_IDs on Linux are 0-101; 0 is left to a user's own ROS session). An id is held by an exclusive, non-blocking
``fcntl.flock`` on ``<lock_dir>/<id>.lock`` (the file stays; the lock goes with the file
descriptor, so a killed run frees its ids), so two runs of the suite at the same time, or a
test and the allocator's own unit test, never share a domain. Within a run the pool walks the
ids round-robin from a start derived from its PID, so a run does not take a domain again that
one of its own tests used (a SIGKILLed participant's leftovers stay with that domain) until it
has gone round. The fixtures are in conftest.py.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import threading
from pathlib import Path
from typing import Iterator, Sequence

#: Where the lock files live: one per id, shared by every run of the suite on this machine.
LOCK_DIR = Path("/tmp/geo_dmp_ros_domains")
#: The benches' default ROS_DOMAIN_IDs (``geo-dmp bench sim``, ``recorder``, ``cell``, ``nodes``,
#: ``faults``; test_ros_domains checks them against the CLI): a bench run on its default beside
#: the suite never shares a domain with a test.
BENCH_DEFAULTS = (29, 47, 60, 61, 62, 63, 69, 101)
#: The ids handed out: ROS's 0-101 on Linux, without 0 (a user's own ROS session) and the
#: benches' defaults.
DOMAIN_IDS = [d for d in range(1, 102) if d not in BENCH_DEFAULTS]


class NoFreeDomain(RuntimeError):
    """Every id of the pool is held, by this run or by other processes."""


class DomainPool:
    """Hands out ROS_DOMAIN_IDs no other holder of the same lock files has.

    ``acquire()`` returns a free id and holds it until ``release(id)`` (or ``release_all()``,
    or the end of the process); ``hold()`` is the same as a context manager.
    """

    def __init__(self, lock_dir: Path | str = LOCK_DIR, ids: Sequence[int] = DOMAIN_IDS) -> None:
        self.lock_dir = Path(lock_dir)
        self.ids = list(ids)
        if not self.ids:
            raise ValueError("a domain pool needs at least one id")
        self._held: dict[int, int] = {}  # id -> the descriptor that holds its lock
        self._next = os.getpid() % len(self.ids)  # index of the id tried first
        self._mutex = threading.Lock()

    def _lock_path(self, domain: int) -> Path:
        return self.lock_dir / f"{domain}.lock"

    def _make_dir(self) -> None:
        if not self.lock_dir.is_dir():
            self.lock_dir.mkdir(parents=True, exist_ok=True)
            with contextlib.suppress(OSError):  # shared by every user on the machine
                os.chmod(self.lock_dir, 0o1777)

    def _try_lock(self, domain: int) -> int | None:
        """The descriptor holding ``domain``'s lock, or None if another holder has it."""
        path = self._lock_path(domain)
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except PermissionError:  # another user's lock file: it can still be locked read-only
            fd = os.open(path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        except BaseException:
            os.close(fd)
            raise
        with contextlib.suppress(OSError):  # who holds it, for whoever looks (best effort)
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        return fd

    def acquire(self) -> int:
        """A ROS_DOMAIN_ID held for the caller until :meth:`release`; :class:`NoFreeDomain`
        if every id is held."""
        with self._mutex:
            self._make_dir()
            n = len(self.ids)
            for k in range(n):
                i = (self._next + k) % n
                domain = self.ids[i]
                if domain in self._held:
                    continue
                fd = self._try_lock(domain)
                if fd is not None:
                    self._held[domain] = fd
                    self._next = (i + 1) % n
                    return domain
            mine = sorted(self._held)
            raise NoFreeDomain(
                f"no free ROS_DOMAIN_ID: all {n} of {self.ids[0]}-{self.ids[-1]} are held "
                f"({len(mine)} by this process{': ' + ', '.join(map(str, mine)) if mine else ''}; the rest by "
                f"other processes, see the PIDs in {self.lock_dir}/<id>.lock). Another run of the suite, "
                f"or a stuck one, holds them: wait for it or end it.")

    def release(self, domain: int) -> None:
        """Free ``domain`` (held by :meth:`acquire`) for other tests and runs."""
        with self._mutex:
            fd = self._held.pop(domain)
            try:
                fcntl.flock(fd, fcntl.LOCK_UN)  # also for any forked copy of the descriptor
            finally:
                os.close(fd)

    def release_all(self) -> None:
        for domain in list(self._held):
            self.release(domain)

    @property
    def held(self) -> list[int]:
        """The ids this pool holds now."""
        return sorted(self._held)

    @contextlib.contextmanager
    def hold(self) -> Iterator[int]:
        """``with pool.hold() as domain:`` a ROS_DOMAIN_ID held for the block."""
        domain = self.acquire()
        try:
            yield domain
        finally:
            self.release(domain)
