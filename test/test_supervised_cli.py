"""run_supervised: a helper's exit code reaches its caller even when the teardown after the
answer hangs with the GIL held (as a DDS participant's teardown holds it); signals reach the
helper once; nothing outlives a killed helper. Real processes, no ROS."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from geo_dmp_ros.tools.supervised_cli import defer_teardown, exit_code, status_code

ROOT = Path(__file__).resolve().parents[1]

HELPER = textwrap.dedent('''
    import ctypes, os, signal, sys, time
    from geo_dmp_ros.tools.supervised_cli import defer_teardown, run_supervised

    # Started as from a terminal, whatever the test runner ignores ("ignore": as a script's
    # background job, which starts with SIGINT ignored).
    signal.signal(signal.SIGINT, signal.SIG_IGN if "ignore" in sys.argv else signal.default_int_handler)

    def hang():
        print("answer", os.getpid(), flush=True)
        # Blocks in C with the GIL held, as the middleware's participant teardown does.
        defer_teardown(lambda: ctypes.PyDLL(None).sleep(60))
        return 3

    def quick():
        print("answer", flush=True)
        defer_teardown(lambda: print("teardown A", flush=True))
        defer_teardown(lambda: print("teardown B", flush=True))
        return 0

    def interrupt():
        seen = []
        if "ignore" not in sys.argv:  # count in a handler: a KeyboardInterrupt can land anywhere
            signal.signal(signal.SIGINT, lambda *_: seen.append(time.monotonic()))
        print("ready", os.getpid(), flush=True)
        end = time.monotonic() + 30
        while time.monotonic() < end and not (seen and time.monotonic() > seen[0] + 1.0):
            time.sleep(0.05)  # a second one would arrive within a second of the first
        print("interrupts", len(seen), flush=True)
        return 130

    def crash():
        print("answer", flush=True)
        os._exit(5)

    def killed():
        os.kill(os.getpid(), 9)

    def refuse():
        raise SystemExit("no such part")

    def orphan():
        print("child", os.getpid(), flush=True)
        signal.alarm(60)  # ends it if the parent's death did not
        signal.pause()  # until a signal: the SIGKILL that follows the parent's

    grace = float(sys.argv[2]) if len(sys.argv) > 2 and sys.argv[2] != "ignore" else 10.0
    raise SystemExit(run_supervised("helper", globals()[sys.argv[1]], grace_s=grace))
''')


@pytest.fixture()
def helper(tmp_path: Path) -> list[str]:
    script = tmp_path / "helper.py"
    script.write_text(HELPER)
    return [sys.executable, str(script)]


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=f"{ROOT}:{os.environ.get('PYTHONPATH', '')}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (ended, not yet reaped by its parent or init) counts as gone.
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"


def _signal_mask(pid: int, field: str) -> int:
    """A signal mask of ``pid`` from /proc (SigIgn: ignored, SigCgt: caught by a handler)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1], 16)
    raise AssertionError(f"no {field} for {pid}")


def _bit(sig: int) -> int:
    return 1 << (sig - 1)


def _gone_within(pid: int, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not _alive(pid):
            return True
        time.sleep(0.05)
    return False


def test_the_answer_comes_back_when_the_teardown_hangs_holding_the_gil(helper) -> None:
    t0 = time.monotonic()
    run = subprocess.run(helper + ["hang", "1"], capture_output=True, text=True, timeout=60, env=_env())
    took = time.monotonic() - t0
    assert run.returncode == 3, run
    word, pid = run.stdout.split()
    assert word == "answer"
    assert "helper: its ROS teardown was still running 1 s after the answer; ended it" in run.stderr, run.stderr
    assert took < 30, took  # grace 1 s + SIGTERM; the hung teardown itself would take 60 s
    assert _gone_within(int(pid), 5)


def test_a_quick_teardown_runs_after_the_answer_last_first(helper) -> None:
    run = subprocess.run(helper + ["quick"], capture_output=True, text=True, timeout=60, env=_env())
    assert run.returncode == 0, run
    assert run.stdout.splitlines() == ["answer", "teardown B", "teardown A"]
    assert run.stderr == ""


@pytest.mark.parametrize("how", ["kill the helper's pid", "killpg the caller's group"])
def test_sigint_reaches_the_helper_once(helper, how) -> None:
    # The caller's own session/group, as a shell script or a terminal would give it.
    proc = subprocess.Popen(helper + ["interrupt"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(), start_new_session=True)
    try:
        line = proc.stdout.readline().split()
        assert line[0] == "ready", line
        if how == "kill the helper's pid":
            proc.send_signal(signal.SIGINT)
        else:
            os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (out, err)
    assert out.split() == ["interrupts", "1"], (out, err)


def test_a_helper_started_ignoring_sigint_keeps_ignoring_it(helper) -> None:
    proc = subprocess.Popen(helper + ["interrupt", "ignore"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env(), start_new_session=True)
    try:
        word, child = proc.stdout.readline().split()
        assert word == "ready"
        # Read from the kernel, no waiting: SIGINT is ignored by the child and not caught
        # (forwarded) by the parent; SIGTERM is forwarded.
        assert _signal_mask(int(child), "SigIgn") & _bit(signal.SIGINT)
        assert not _signal_mask(proc.pid, "SigCgt") & _bit(signal.SIGINT)
        deadline = time.monotonic() + 10.0  # the parent installs its forwarding right after the fork
        while not _signal_mask(proc.pid, "SigCgt") & _bit(signal.SIGTERM) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _signal_mask(proc.pid, "SigCgt") & _bit(signal.SIGTERM)
        proc.send_signal(signal.SIGINT)
        proc.send_signal(signal.SIGTERM)  # forwarded; the child has no handler for it and dies
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, (out, err)
    assert "interrupts" not in out, out


def test_a_helper_that_dies_without_an_answer_gives_its_own_status(helper) -> None:
    crash = subprocess.run(helper + ["crash"], capture_output=True, text=True, timeout=60, env=_env())
    assert (crash.returncode, crash.stdout) == (5, "answer\n"), crash
    killed = subprocess.run(helper + ["killed"], capture_output=True, text=True, timeout=60, env=_env())
    assert killed.returncode == 128 + signal.SIGKILL, killed
    refused = subprocess.run(helper + ["refuse"], capture_output=True, text=True, timeout=60, env=_env())
    assert (refused.returncode, refused.stderr) == (1, "no such part\n"), refused


def test_nothing_outlives_a_killed_helper(helper) -> None:
    proc = subprocess.Popen(helper + ["orphan"], stdout=subprocess.PIPE, text=True, env=_env())
    try:
        word, pid = proc.stdout.readline().split()
        assert word == "child"
        assert _alive(int(pid))
        proc.kill()  # as subprocess.run does on its timeout
        proc.wait(timeout=10)
        assert _gone_within(int(pid), 5), f"child {pid} outlived its killed parent"
    finally:
        if proc.poll() is None:
            proc.kill()


def test_outside_a_supervised_child_nothing_is_deferred() -> None:
    ran = []
    assert defer_teardown(lambda: ran.append(1)) is False
    assert ran == []


def test_exit_codes_read_as_a_shell_reads_them(capsys) -> None:
    assert exit_code(SystemExit()) == 0 and exit_code(SystemExit(4)) == 4
    assert exit_code(SystemExit("bad")) == 1 and capsys.readouterr().err == "bad\n"
    assert status_code(7 << 8) == 7  # exited 7
    assert status_code(signal.SIGTERM) == 128 + signal.SIGTERM  # killed by SIGTERM
