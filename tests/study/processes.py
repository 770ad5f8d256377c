"""What the fault tests that drive real ``study`` processes share: the environment a child process runs in, a wait
for a condition with a deadline, whether a process still runs, and a command run to its end or SIGKILLed at a
line of its output."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT


def child_env(**extra: str) -> dict:
    """This process's environment for a ``study`` child: this checkout on its path, headless rendering, and
    ``extra`` (e.g. ``AUGSTUDY_LEASE_SECONDS``)."""
    return {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **extra}


def until(what, seconds: float, step: float = 0.3):
    """``what()``'s first truthy value, polled every ``step`` s; fails the test, naming ``what``'s docstring, when
    none comes within ``seconds``."""
    deadline = time.time() + seconds
    while time.time() < deadline:
        value = what()
        if value:
            return value
        time.sleep(step)
    pytest.fail(f"not within {seconds} s: {what.__doc__}")


def _stat(pid: int) -> list[str]:
    """The fields of /proc/PID/stat after the command's name (state, parent, ...): the name, in parentheses,
    may hold spaces and parentheses itself."""
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie nobody reaped has ended)."""
    try:
        return _stat(pid)[0] != "Z"
    except (OSError, IndexError):
        return False


def parent_of(pid: int) -> int:
    """The process id of ``pid``'s parent."""
    return int(_stat(pid)[1])


def run_or_kill_at(cmd: list[str], env: dict, kill_at: str | None = None, timeout: float = 120,
                   with_children: bool = False) -> str:
    """``cmd`` run to its end (which must succeed), or SIGKILLed as soon as its output says ``kill_at`` (with
    ``with_children``, together with every process it started: its whole session); its output (stdout and
    stderr)."""
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    out = []
    try:
        for line in p.stdout:
            out.append(line)
            if kill_at and kill_at in line:
                (os.killpg if with_children else os.kill)(p.pid, signal.SIGKILL)
                break
        p.wait(timeout=timeout)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert kill_at or p.returncode == 0, "".join(out)
    return "".join(out)
