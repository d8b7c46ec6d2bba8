"""Child processes of the benches and the multi-process tests: start a node (or any command)
with its output in a log file, signal it, stop it by its PID only.

Every process is started on a ROS_DOMAIN_ID of the caller's choice with discovery kept on this
machine (:func:`ros_env`). Stopping sends one signal (SIGTERM unless told otherwise) to our own
child by PID, waits, and SIGKILLs what is still there after the timeout (:func:`stop_process`;
:func:`stop_processes` for several at once with one deadline). :class:`NodeProcess` is a node
that a bench starts, kills, freezes and restarts under one log.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO, Any, Mapping, Sequence

from ..dds_env import local_dds_env

#: The console scripts of the nodes sit next to this interpreter.
BIN = Path(sys.executable).parent


def ros_env(domain: int, unbuffered: bool = True) -> dict[str, str]:
    """This process's environment with ROS_DOMAIN_ID ``domain``, DDS on this machine
    (:func:`~geo_dmp_ros.dds_env.local_dds_env`) and (``unbuffered``) PYTHONUNBUFFERED=1, so
    that a child's log is complete when it is read."""
    env = local_dds_env(ROS_DOMAIN_ID=str(domain))
    if unbuffered:
        env["PYTHONUNBUFFERED"] = "1"
    return env


def param_args(params: Mapping[str, Any]) -> list[str]:
    """``-p name:=value`` arguments of ``params`` (bools as true/false, sequences as a list of
    quoted strings)."""
    args: list[str] = []
    for k, v in params.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, (list, tuple)):
            v = "[" + ",".join(f"'{x}'" for x in v) + "]"
        args += ["-p", f"{k}:={v}"]
    return args


def start_process(cmd: Sequence[str], env: Mapping[str, str], log: Path | IO[str] | int,
                  new_session: bool = False) -> subprocess.Popen:
    """Start ``cmd`` with stdout and stderr into ``log`` (a path, created afresh, an open
    file, or ``subprocess.DEVNULL``). ``new_session``: a session (process group) of its own, so that a Ctrl-C on the
    terminal reaches the caller only, which then stops its children itself."""
    if isinstance(log, Path):
        with log.open("w") as fh:
            return subprocess.Popen(list(cmd), env=dict(env), stdout=fh, stderr=subprocess.STDOUT,
                                    start_new_session=new_session)
    return subprocess.Popen(list(cmd), env=dict(env), stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=new_session)


def start_node(exe: str, domain: int, params: Mapping[str, Any], log: Path) -> subprocess.Popen:
    """Start the console script ``exe`` (next to this interpreter) on ``domain`` with ``-p``
    parameters ``params`` (:func:`param_args`), output into ``log``."""
    return start_process([str(BIN / exe), "--ros-args", *param_args(params)], ros_env(domain), log)


def stop_process(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 10.0,
                 kill_wait: float = 5.0, resume: bool = False) -> int:
    """Signal our own process by PID with ``sig`` and wait up to ``timeout`` s; SIGKILL it if
    it does not go (and wait ``kill_wait`` s). ``resume``: SIGCONT first, in case it is stopped.
    Returns its exit code."""
    if proc.poll() is None:
        if resume:
            proc.send_signal(signal.SIGCONT)
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(kill_wait)
    return int(proc.returncode)


def stop_processes(procs: Sequence[subprocess.Popen], timeout: float = 15.0,
                   kill_wait: float = 10.0) -> list[int]:
    """SIGTERM every one of ``procs`` still running (our own, by PID), wait up to ``timeout`` s
    for all of them together, SIGKILL what is left; returns their exit codes in order. SIGINT
    and SIGTERM to this process are held off meanwhile, so a second Ctrl-C does not leave
    processes behind."""
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    codes: list[int] = []
    try:
        for p in procs:
            if p.poll() is None:
                try:
                    p.send_signal(signal.SIGTERM)
                except ProcessLookupError:
                    pass
        end = time.monotonic() + timeout
        for p in procs:
            try:
                p.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=kill_wait)
            codes.append(p.returncode)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return codes


class NodeProcess:
    """One node executable as a child process (its own process group), output to a log file
    that lives as long as this object and collects every (re)start.

    Parameters
    ----------
    exe : str
        Console script name (next to this Python interpreter).
    ros_args : sequence of str
        Arguments after ``--ros-args``.
    domain_id : int
        ROS_DOMAIN_ID for the child; discovery is kept on localhost.
    """

    def __init__(self, exe: str, ros_args: Sequence[str], domain_id: int) -> None:
        self.exe = exe
        self.ros_args = list(ros_args)
        self.domain_id = domain_id
        self.proc: subprocess.Popen | None = None
        self._log = tempfile.NamedTemporaryFile("w+", prefix=f"{exe}_", suffix=".log", delete=False)
        self.log_path = Path(self._log.name)

    def start(self) -> "NodeProcess":
        self._log.write(f"--- start {time.strftime('%H:%M:%S')}\n")
        self._log.flush()
        self.proc = start_process([str(BIN / self.exe), "--ros-args", *self.ros_args],
                                  ros_env(self.domain_id, unbuffered=False), self._log, new_session=True)
        return self

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        """Send ``sig`` to this process only (by its PID)."""
        if self.alive():
            os.kill(self.pid, sig)

    def kill(self) -> None:
        """SIGKILL, then reap."""
        if self.proc is None:
            return
        if self.alive():
            os.kill(self.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self, timeout: float = 10.0) -> None:
        """SIGCONT (in case it is stopped) and SIGTERM; SIGKILL after ``timeout``."""
        if self.proc is not None:
            stop_process(self.proc, signal.SIGTERM, timeout, kill_wait=10.0, resume=True)

    def log_tail(self, chars: int = 3000) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")[-chars:]

    def close(self) -> None:
        self.stop()
        self._log.close()
        self.log_path.unlink(missing_ok=True)
