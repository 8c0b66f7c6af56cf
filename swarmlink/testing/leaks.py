"""What a test leaves behind in this process: live child processes, threads and sockets.

A fixture that starts real components proves at teardown that it stopped them, as python-can's own
tests check their threads. Child processes and sockets are read from Linux's ``/proc``; where it is
absent only threads are checked. Standard library only: the pytest plugin imports this module at
every pytest start.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

PROC_SELF = Path("/proc/self")
GRACE_S = 5.0  # a SIGTERMed child or a closing thread gets this long before it counts as leaked
#: threads a library starts once per process and keeps by design (tqdm's monitor), not leaks
PROCESS_LIFETIME_THREADS = ("TMonitor",)


@dataclass(frozen=True)
class Snapshot:
    """What is alive now: child pids, threads (by ident) and sockets (by inode)."""

    children: frozenset[int]
    threads: frozenset[int]
    sockets: frozenset[str]

    def __or__(self, other: Snapshot) -> Snapshot:
        return Snapshot(self.children | other.children, self.threads | other.threads,
                        self.sockets | other.sockets)

    def __sub__(self, other: Snapshot) -> Snapshot:
        return Snapshot(self.children - other.children, self.threads - other.threads,
                        self.sockets - other.sockets)

    def __bool__(self) -> bool:
        return bool(self.children or self.threads or self.sockets)


EMPTY = Snapshot(frozenset(), frozenset(), frozenset())


def live_children() -> frozenset[int]:
    """This process's children that still run (zombies, already dead, are not counted)."""
    pids: set[int] = set()
    try:
        tasks = list((PROC_SELF / "task").iterdir())
    except OSError:
        return frozenset()
    for task in tasks:
        try:
            pids.update(int(p) for p in (task / "children").read_text().split())
        except OSError:
            continue
    return frozenset(p for p in pids if _state(p) not in ("Z", "X", None))


def _state(pid: int) -> str | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rpartition(")")[2].split()[0]


def open_sockets() -> frozenset[str]:
    """``socket:[inode]`` of every socket this process holds open."""
    out: set[str] = set()
    try:
        fds = os.listdir(PROC_SELF / "fd")
    except OSError:
        return frozenset()
    for fd in fds:
        try:
            target = os.readlink(PROC_SELF / "fd" / fd)
        except OSError:
            continue
        if target.startswith("socket:"):
            out.add(target)
    return frozenset(out)


def live_threads() -> frozenset[int]:
    return frozenset(
        t.ident for t in threading.enumerate()
        if t.ident is not None and type(t).__name__ not in PROCESS_LIFETIME_THREADS
    )  # fmt: skip


def snapshot() -> Snapshot:
    return Snapshot(live_children(), live_threads(), open_sockets())


def leaked(before: Snapshot, exempt: Snapshot = EMPTY, grace_s: float = GRACE_S) -> list[str]:
    """What appeared since ``before`` and is still alive after ``grace_s`` (``exempt``: what a
    longer-lived owner holds, such as a module-scoped fixture), each named for the reader."""
    end = time.monotonic() + grace_s
    while True:
        new = snapshot() - before - exempt
        if not new or time.monotonic() >= end:
            break
        time.sleep(0.05)
    names = {t.ident: t.name for t in threading.enumerate()}
    return ([f"child process {p} ({_cmdline(p)})" for p in sorted(new.children)]
            + [f"thread {names.get(i, i)!r}" for i in sorted(new.threads)]
            + [f"socket {s}" for s in sorted(new.sockets)])


def _cmdline(pid: int) -> str:
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return "?"
    return " ".join(raw.decode(errors="replace").split("\0")).strip()[:200]
