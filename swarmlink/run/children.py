"""Child processes: start one, read its ready line, watch it, stop it (runs, tests, benchmarks).

Every swarmlink daemon announces itself with a ready line
(:class:`~swarmlink.adapters.contracts.ReadyLine`) on its first stdout line; its stderr goes to a
log file. Stopping is SIGTERM (each daemon then writes what it leaves behind), SIGKILL after
``STOP_S``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Self

from swarmlink.adapters.contracts import ReadyLine
from swarmlink.errors import ProtocolError, SwarmlinkError

PR_SET_PDEATHSIG = 1  # linux/prctl.h
_libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True) if sys.platform == "linux" else None

STARTUP_S = 60.0  # generous: a cold interpreter importing JSBSim, N of them on 2 cores
STOP_S = 10.0  # SIGTERM, then this long to finish writing, then SIGKILL


class ChildError(SwarmlinkError, RuntimeError):
    """A child did not start: names the command, its exit code and what it printed."""


def python_module(module: str, *args: object) -> list[str]:
    """The argv of ``python -m module args...`` in this interpreter."""
    return [sys.executable, "-m", module, *(str(a) for a in args)]


def _die_with(parent_pid: int, nice: int = 0) -> Callable[[], None]:
    """For ``preexec_fn``: the child gets SIGTERM when its parent dies, even by SIGKILL, so a
    killed orchestrator leaves no swarm running (Linux ``PR_SET_PDEATHSIG``; elsewhere nothing).
    The kernel sends it when the *thread* that started the child ends, so children are started
    from a thread that lives as long as they should (the main one, here). A parent that died
    before the call is caught by the ppid check."""

    def arm() -> None:
        if _libc is not None:
            _libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
            if os.getppid() != parent_pid:
                os._exit(1)
        if nice:
            os.nice(nice)

    return arm


def first_line(proc: subprocess.Popen[str], timeout_s: float) -> str:
    """The child's first line of stdout, stripped; "" when it exits or stays silent for
    ``timeout_s`` (a child that hangs without a word must not hang its parent)."""
    assert proc.stdout is not None
    end = time.monotonic() + timeout_s
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while (left := end - time.monotonic()) > 0.0:
            if sel.select(timeout=min(left, 0.5)):
                return proc.stdout.readline().strip()
            if proc.poll() is not None:
                return ""
    return ""


class Child:
    """One child process, up once its ready line has been read (else :class:`ChildError`)."""

    def __init__(
        self, name: str, argv: list[str], log_path: Path | None = None,
        startup_s: float = STARTUP_S, env: dict[str, str] | None = None, nice: int = 0,
    ):  # fmt: skip
        self.name = name
        self.log_path = log_path
        self._log: IO[str] | None = open(log_path, "w") if log_path is not None else None
        self.proc = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
            stderr=self._log if self._log is not None else subprocess.DEVNULL,
            preexec_fn=_die_with(os.getpid(), nice), env=env,
        )  # fmt: skip
        self.died_at_s: float | None = None
        line = first_line(self.proc, startup_s)
        try:
            self.ready = ReadyLine.parse(line)
        except ProtocolError:
            self.stop()
            raise ChildError(
                f"{name} ({' '.join(argv)}) did not start within {startup_s:g} s: exit "
                f"{self.proc.returncode}; first line {line!r}; stderr: {self._stderr_tail()}"
            ) from None

    def _stderr_tail(self) -> str:
        if self.log_path is None:
            return "(not kept)"
        try:
            return self.log_path.read_text()[-800:]
        except OSError:
            return "(unreadable)"

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def cpu_s(self) -> float | None:
        """CPU seconds (user + system) the process has used so far; None once it is gone, or
        where there is no /proc (fields 14 and 15 of /proc/PID/stat, proc(5))."""
        try:
            stat = Path(f"/proc/{self.proc.pid}/stat").read_text()
        except OSError:
            return None
        fields = stat.rsplit(")", 1)[1].split()  # the name in parentheses may hold spaces
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def terminate(self) -> None:
        if self.alive:
            self.proc.terminate()

    def stop(self, timeout_s: float = STOP_S) -> None:
        """SIGTERM, up to ``timeout_s`` to finish, then SIGKILL; the pipes and the log closed."""
        self.terminate()
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        if self._log is not None:
            self._log.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


@dataclass
class Supervisor:
    """A run's children: started in order, their deaths recorded once, all stopped at the end."""

    log_dir: Path
    env: dict[str, str] | None = None  # every child's environment (None: this process's)
    children: list[Child] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)

    def start(self, name: str, argv: list[str], nice: int = 0) -> Child:
        """Start child ``name``; ``nice`` > 0 lowers its scheduling priority (nice(2))."""
        child = Child(name, argv, self.log_dir / f"{name}.log", env=self.env, nice=nice)
        self.children.append(child)
        return child

    def child(self, name: str) -> Child:
        return next(c for c in self.children if c.name == name)

    def record(self, t_s: float, process: str, event: str, **extra: Any) -> None:
        self.events.append({"t_s": round(t_s, 3), "process": process, "event": event, **extra})

    def check(self, t_s: float) -> list[Child]:
        """Children that died since the last check, each recorded once with its exit code."""
        dead = [c for c in self.children if c.died_at_s is None and not c.alive]
        for c in dead:
            c.died_at_s = t_s
            self.record(t_s, c.name, "died", exit_code=c.proc.returncode)
        return dead

    def cpu_by_kind(self) -> dict[str, float]:
        """CPU seconds so far per kind of child (``sitl``, ``agent``, ``hub``, ...: the name
        before its unit number), of the children still running."""
        out: dict[str, float] = {}
        for c in self.children:
            used = c.cpu_s() if c.alive else None
            if used is not None:
                kind = c.name.split("-")[0]
                out[kind] = out.get(kind, 0.0) + used
        return out

    def stop_all(self) -> None:
        """SIGTERM to every child at once (last started first), then each is waited for."""
        for c in reversed(self.children):
            c.terminate()
        end = time.monotonic() + STOP_S
        for c in reversed(self.children):
            c.stop(max(0.1, end - time.monotonic()))
