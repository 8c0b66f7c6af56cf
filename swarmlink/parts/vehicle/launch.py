"""Start a ``swarmlink-sitl`` child process and learn its port (for tests and the benchmarks).

The child prints ``swarmlink-sitl sysid=N udp=HOST:PORT`` first; :class:`SitlProcess` reads that
line, so ``--port 0`` (OS-chosen) works. Closing terminates the child, then kills it if it lingers.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Self

from swarmlink.errors import SwarmlinkError
from swarmlink.procutil import first_line

STARTUP_TIMEOUT_S = 30.0  # a cold interpreter importing JSBSim and pymavlink on a loaded machine


class SitlStartError(SwarmlinkError, RuntimeError):
    """The child exited or printed something else before announcing its port."""


class SitlProcess:
    """One SITL child; ``args`` are ``swarmlink-sitl`` arguments. Use as a context manager."""

    def __init__(self, args: Sequence[str], stderr_path: Path | None = None):
        self._stderr: IO[bytes] | int
        self._stderr = open(stderr_path, "wb") if stderr_path else subprocess.DEVNULL
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "swarmlink.parts.vehicle", *args],
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            stdin=subprocess.DEVNULL,
            text=True,
        )
        line = first_line(self.proc, STARTUP_TIMEOUT_S)
        if not line.startswith("swarmlink-sitl "):
            self.close()
            raise SitlStartError(
                f"SITL did not announce its port within {STARTUP_TIMEOUT_S:g} s "
                f"(exit {self.proc.poll()}): {line!r}"
            )
        fields = dict(f.split("=", 1) for f in line.split()[1:])
        self.system_id = int(fields["sysid"])
        host, port = fields["udp"].rsplit(":", 1)
        self.address = (host, int(port))

    @property
    def port(self) -> int:
        return self.address[1]

    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        if not isinstance(self._stderr, int):
            self._stderr.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
