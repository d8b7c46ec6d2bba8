"""A command-line helper's answer never waits on its ROS teardown.

A one-shot helper (``call_trigger``, ``wait_for``, ``record_demos``, ``geo-dmp``) has done its
job once it has printed its answer and knows its exit code; destroying its node and DDS
participant afterwards is housekeeping. That housekeeping can hang: CI saw ``call_trigger``
print the encoder's answer and then never exit (killed by its caller after 320 s). The
middleware holds the GIL while it tears down a participant (a Python thread stood still for
the whole 12-23 ms of it, measured here), so no Python timer in the same process can end a
hung teardown with the right exit code.

:func:`run_supervised` therefore runs the helper in a forked child, before anything of ROS is
imported or started, and stays in the parent, which never touches ROS:

- the child runs ``main()``; a client node's teardown registered with :func:`defer_teardown`
  waits until ``main`` has returned; the child then reports its exit code to the parent through
  a pipe, tears down, and exits normally;
- the parent returns the reported code as soon as the child has exited, or after
  ``grace_s`` seconds of teardown, saying so on stderr and ending the child (SIGTERM, then
  SIGKILL): the caller gets the helper's real answer, at most ``grace_s`` late;
- a child that dies without reporting (a crash, a signal) gives its own exit status
  (128 + signal number for a signal, as a shell reports it).

Signals: the child runs in its own process group and the parent forwards SIGINT, SIGTERM and
SIGHUP to it, so Ctrl-C in a terminal, ``kill -INT`` on the helper's PID and a ``killpg`` of
the caller's group each reach the child exactly once (in one group, a terminal's Ctrl-C would
reach it twice: directly and forwarded); a signal the helper was started ignoring (SIGINT in a
script's background job, SIGHUP under nohup) stays ignored. The child dies with the parent (``PR_SET_PDEATHSIG``),
so a caller that SIGKILLs the helper on a timeout leaves nothing behind.

Only for the top level of a program (``if __name__ == "__main__"`` or a console script):
a test calling ``main()`` in its own process gets the unsupervised behaviour (teardown in
place), since :func:`defer_teardown` declines outside a supervised child.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
import traceback
from typing import Callable

#: Seconds the parent waits for the child's teardown after it has reported its exit code. The
#: teardown (node destroyed, rclpy shut down, the context collected) took 24-58 ms in five runs
#: here; the rest is room for a host that stalls the machine for seconds now and then.
TEARDOWN_GRACE_S = 10.0
#: Seconds between the SIGTERM of a hung child and its SIGKILL.
TERM_TO_KILL_S = 2.0
FORWARDED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_PR_SET_PDEATHSIG = 1

# In a supervised child: the pipe's write end (None once reported) and the deferred teardowns.
_report_fd: int | None = None
_deferred: list[Callable[[], None]] | None = None


def defer_teardown(teardown: Callable[[], None]) -> bool:
    """In a supervised child, run ``teardown`` after the exit code is reported and return True;
    elsewhere return False (the caller tears down in place). Deferred teardowns run last-in,
    first-out, as nested ``with`` blocks would (:func:`run_deferred_teardowns`)."""
    if _deferred is None:
        return False
    _deferred.append(teardown)
    return True


def run_deferred_teardowns() -> None:
    """Run the deferred teardowns now, last first (a second client node in the same helper
    needs the first one's rclpy shut down before it initialises its own); errors are printed."""
    while _deferred:
        try:
            _deferred.pop()()
        except Exception:
            traceback.print_exc()


def exit_code(exc: SystemExit) -> int:
    """The process exit code ``raise SystemExit(exc.code)`` gives (a message: printed, 1)."""
    if exc.code is None:
        return 0
    if isinstance(exc.code, int):
        return exc.code
    print(exc.code, file=sys.stderr)
    return 1


def status_code(status: int) -> int:
    """A ``waitpid`` status as a shell reports it: the exit code, or 128 + the signal number."""
    if os.WIFSIGNALED(status):
        return 128 + os.WTERMSIG(status)
    return os.WEXITSTATUS(status)


def run_supervised(name: str, main: Callable[[], int | None], grace_s: float = TEARDOWN_GRACE_S) -> int:
    """Run ``main()`` in a forked child and return its exit code (see the module docstring).

    Parameters
    ----------
    name : str
        The helper's name, for the message on a hung teardown.
    main : callable
        The helper; returns its exit code (None: 0) or raises SystemExit.
    grace_s : float
        Seconds the child may take to tear down after it has reported its exit code.

    Returns
    -------
    int
        In the parent, the child's exit code. In the child, the same code, after its teardown
        (the caller raises SystemExit with it, so the child ends through normal finalisation).
    """
    sys.stdout.flush()
    sys.stderr.flush()
    read_fd, write_fd = os.pipe()
    # Blocked across the fork: a signal that comes before the parent's forwarding is installed
    # waits for it instead of ending the parent (the child's output may already be out).
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, FORWARDED_SIGNALS)
    pid = os.fork()
    if pid == 0:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        os.close(read_fd)
        return _run_child(main, write_fd)
    os.close(write_fd)
    try:  # also here, as a shell does: no window in which the child shares our group
        os.setpgid(pid, pid)
    except OSError:  # the child has done it, or is gone
        pass
    return _supervise(name, pid, read_fd, grace_s, blocked)


def _run_child(main: Callable[[], int | None], write_fd: int) -> int:
    global _report_fd, _deferred
    parent = os.getppid()
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the child may outlive a killed parent
        pass
    if os.getppid() != parent:  # the parent died before the death signal was armed
        os._exit(128 + signal.SIGKILL)
    os.setpgid(0, 0)
    _report_fd, _deferred = write_fd, []
    try:
        code = int(main() or 0)
    except SystemExit as exc:
        code = exit_code(exc)
    except KeyboardInterrupt:
        code = 130
    except BaseException:
        traceback.print_exc()
        code = 1
    # A late Ctrl-C must not cut the report or the teardown short.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _report(code)
    run_deferred_teardowns()
    _deferred = None
    return code


def _report(code: int) -> None:
    global _report_fd
    sys.stdout.flush()
    sys.stderr.flush()
    if _report_fd is not None:
        try:
            os.write(_report_fd, f"{code}\n".encode())
        finally:
            os.close(_report_fd)
            _report_fd = None


def _supervise(name: str, pid: int, read_fd: int, grace_s: float, blocked: set) -> int:
    def forward(signum: int, _frame: object) -> None:
        try:
            os.kill(pid, signum)
        except ProcessLookupError:
            pass

    for sig in FORWARDED_SIGNALS:
        # An ignored one stays ignored, by both (the child inherits SIG_IGN): a script's
        # background job ignores SIGINT, nohup SIGHUP, as the helper did unsupervised.
        if signal.getsignal(sig) != signal.SIG_IGN:
            signal.signal(sig, forward)
    signal.pthread_sigmask(signal.SIG_SETMASK, blocked)  # what came meanwhile is forwarded now
    # Up to the report's newline, not EOF: a process the child forked may hold the pipe open.
    reported = b""
    while not reported.endswith(b"\n") and (chunk := os.read(read_fd, 64)):
        reported += chunk
    os.close(read_fd)
    if not reported.endswith(b"\n"):  # EOF first: the child ended without a report
        return status_code(os.waitpid(pid, 0)[1])
    code = int(reported)
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline:
        if os.waitpid(pid, os.WNOHANG)[0]:
            return code
        time.sleep(0.02)
    print(f"{name}: its ROS teardown was still running {grace_s:g} s after the answer; "
          f"ended it (pid {pid})", file=sys.stderr, flush=True)
    _end(pid)
    return code


def _end(pid: int) -> None:
    """SIGTERM our child ``pid``, SIGKILL it if it is still there after TERM_TO_KILL_S; reap it."""
    os.kill(pid, signal.SIGTERM)  # an unreaped child exists (a zombie at least): no lookup error
    deadline = time.monotonic() + TERM_TO_KILL_S
    while time.monotonic() < deadline:
        if os.waitpid(pid, os.WNOHANG)[0]:
            return
        time.sleep(0.02)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
